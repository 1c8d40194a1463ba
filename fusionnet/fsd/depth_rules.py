"""Free space from depth (SPEC §4): a pixel is free when its 3D point lies on the floor.

A pixel's 3D point is its camera ray times its depth; its height above the floor is
``h = H_C + up . (ray * depth)``, ``up`` the floor's normal (the LiDAR frame's z axis) in camera
coordinates: the third column of the extrinsics' rotation (``Extrinsics.up``), so a camera pitched
down towards the floor is handled; without extrinsics the camera is taken as level (for the
equirectangular camera ``up . ray = -sin(alpha)``, so ``h = H_C - r sin(alpha)``).

Deterministic rule: ``|h| < tau``. With a Gaussian depth ``N(mu, sigma^2)``, ``h`` is Gaussian too
and ``P(|h| < tau)`` is the uncertainty-aware rule.
"""

from __future__ import annotations

import math

import torch

from fusionnet.geometry.camera import CameraModel
from fusionnet.geometry.pinhole import PinholeCamera


def level_up(camera: CameraModel) -> tuple[float, float, float]:
    """The floor's normal in the coordinates of a level camera: ``-y`` for a pinhole camera (optical
    frame, y down), ``z`` for the equirectangular one (x forward, y left, z up)."""
    return (0.0, -1.0, 0.0) if isinstance(camera, PinholeCamera) else (0.0, 0.0, 1.0)


def up_component(camera: CameraModel, dtype=torch.float32, device=None, extrinsics=None) -> torch.Tensor:
    """``up . ray`` per pixel (H, W): the component of each pixel's ray along the floor's normal,
    which ``extrinsics`` (LiDAR -> camera; its ``up``) gives; without them the camera is level."""
    rays = camera.rays(dtype, device)
    level = level_up(camera)
    up = level if extrinsics is None else tuple(float(v) for v in extrinsics.up)
    if up == level:  # the level camera's own component (exactly: no rounding of a dot product)
        return -rays[..., 1] if isinstance(camera, PinholeCamera) else rays[..., 2]
    return rays @ torch.tensor(up, dtype=rays.dtype, device=rays.device)


def height_above_floor(depth: torch.Tensor, camera: CameraModel, h_c: float, extrinsics=None) -> torch.Tensor:
    """Height (m) of each pixel's 3D point above the floor, same shape as ``depth`` (..., H, W)."""
    return h_c + up_component(camera, depth.dtype, depth.device, extrinsics) * depth


def free_from_depth(
    depth: torch.Tensor, camera: CameraModel, h_c: float, tau: float = 0.05, extrinsics=None
) -> torch.Tensor:
    """Boolean free-space mask ``|h| < tau``; pixels with depth <= 0 or non-finite are not free."""
    if depth.shape[-2:] != (camera.height, camera.width):
        raise ValueError(f"depth {tuple(depth.shape)} does not match the camera ({camera.height}, {camera.width})")
    h = height_above_floor(depth, camera, h_c, extrinsics)
    return (h.abs() < tau) & (depth > 0) & torch.isfinite(depth)


def free_probability(
    depth: torch.Tensor,
    variance: torch.Tensor,
    camera: CameraModel,
    h_c: float,
    tau: float = 0.05,
    extrinsics=None,
) -> torch.Tensor:
    """``P(|h| < tau)`` under ``depth ~ N(mu, var)``: ``h ~ N(H_C + u mu, u^2 var)`` with ``u = up . ray``."""
    if variance.shape != depth.shape:
        raise ValueError(f"variance {tuple(variance.shape)} does not match depth {tuple(depth.shape)}")
    u = up_component(camera, depth.dtype, depth.device, extrinsics)
    m = h_c + u * depth
    s = (u.abs() * variance.clamp_min(0).sqrt()).clamp_min(1e-6)
    cdf = lambda z: 0.5 * (1 + torch.erf(z / math.sqrt(2)))  # noqa: E731
    p = cdf((tau - m) / s) - cdf((-tau - m) / s)
    return torch.where((depth > 0) & torch.isfinite(depth), p, torch.zeros_like(p))
