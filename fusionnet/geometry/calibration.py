"""Extrinsic calibration from a circle-target (SPEC §2, paper §4.1.1).

The paper adjusts ``H_C, H_L, dx, dy`` by hand until the circles of a 37.5 x 26.5 cm board
overlap in both sensors. Here they are estimated by non-linear least squares on the
reprojection error of the circle centres (3D in the LiDAR, 2D in the image).

Identifiability: the projection depends on the heights only through ``H_C - H_L``. The
absolute LiDAR height ``H_L`` comes from the floor: give LiDAR returns on the floor
(``floor_points``) and it is their median ``-z``; otherwise ``H_L`` is kept at its initial value.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from scipy.optimize import least_squares

from fusionnet.geometry.camera import CameraModel
from fusionnet.geometry.extrinsics import PAPER_RIG, Extrinsics

TARGET_SIZE = (0.375, 0.265)
"""Spacing of the four circle centres of the paper's board (width, height), metres."""

OPTICAL_FROM_BODY = ((0.0, -1.0, 0.0), (0.0, 0.0, -1.0), (1.0, 0.0, 0.0))
"""Axis change from the paper's camera frame (x fwd, y left, z up) to an optical frame
(x right, y down, z forward), for calibrating a pinhole camera with the paper's parameters."""


def target_circle_centres(
    centre: Sequence[float], yaw: float = 0.0, size: tuple[float, float] = TARGET_SIZE
) -> torch.Tensor:
    """The four circle centres (4, 3) of an upright board at ``centre`` (LiDAR frame), facing the
    sensor, turned by ``yaw`` radians about the vertical."""
    w, h = size
    c = torch.as_tensor(centre, dtype=torch.float64)
    offs = torch.tensor([[-w / 2, h / 2], [w / 2, h / 2], [w / 2, -h / 2], [-w / 2, -h / 2]], dtype=torch.float64)
    facing = math.atan2(float(c[1]), float(c[0])) + yaw
    lateral = torch.tensor([-math.sin(facing), math.cos(facing), 0.0], dtype=torch.float64)
    up = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    return c + offs[:, :1] * lateral + offs[:, 1:] * up


@dataclass
class CalibrationResult:
    """Estimated paper-form extrinsics and the fit quality.

    Attributes:
        h_c, h_l, dx, dy: metres. ``rpy``: radians (zeros unless estimated).
        rms_px: root-mean-square reprojection residual in pixels at the optimum.
        residuals_px: (N,) per-correspondence residual norms.
        initial_rms_px: the same at the initial guess.
    """

    h_c: float
    h_l: float
    dx: float
    dy: float
    rpy: tuple[float, float, float]
    rms_px: float
    initial_rms_px: float
    residuals_px: np.ndarray = field(repr=False)
    success: bool = True
    message: str = ""

    def extrinsics(self, axes=None) -> Extrinsics:
        e = Extrinsics.paper(self.h_c, self.h_l, self.dx, self.dy, self.rpy)
        if axes is None:
            return e
        a = torch.eye(4, dtype=torch.float64)
        a[:3, :3] = torch.as_tensor(axes, dtype=torch.float64)
        return Extrinsics(a @ e.matrix)


def _check_correspondences(points, pixels, n_par: int) -> tuple[torch.Tensor, torch.Tensor]:
    pts = torch.as_tensor(points, dtype=torch.float64)
    pix = torch.as_tensor(pixels, dtype=torch.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {tuple(pts.shape)}")
    if pix.shape != (pts.shape[0], 2):
        raise ValueError(f"pixels must have shape ({pts.shape[0]}, 2), got {tuple(pix.shape)}")
    if not (torch.isfinite(pts).all() and torch.isfinite(pix).all()):
        raise ValueError("correspondences contain NaN or inf")
    if 2 * pts.shape[0] < n_par + 1:
        raise ValueError(f"need at least {(n_par + 2) // 2} correspondences, got {pts.shape[0]}")
    return pts, pix


def _initial_values(initial: dict | None) -> dict:
    init = dict(PAPER_RIG)
    if initial:
        unknown = set(initial) - set(init)
        if unknown:
            raise ValueError(f"unknown initial keys {sorted(unknown)}; expected {sorted(init)}")
        init.update({k: float(v) for k, v in initial.items()})
    return init


def _floor_height(floor_points) -> float:
    """``H_L`` from LiDAR returns on the floor: minus their median z."""
    fp = torch.as_tensor(floor_points, dtype=torch.float64)
    if fp.ndim != 2 or fp.shape[1] != 3 or fp.shape[0] == 0:
        raise ValueError(f"floor_points must have shape (M>0, 3), got {tuple(fp.shape)}")
    fp = fp[torch.isfinite(fp).all(1)]
    return float(-fp[:, 2].median())


def calibrate_extrinsics(
    points: torch.Tensor,
    pixels: torch.Tensor,
    camera: CameraModel,
    initial: dict | None = None,
    estimate_rotation: bool = False,
    floor_points: torch.Tensor | None = None,
    axes=None,
) -> CalibrationResult:
    """Fit ``H_C, H_L, dx, dy`` (and optionally roll/pitch/yaw) to 2D-3D correspondences.

    Args:
        points: (N, 3) target points (circle centres) in the LiDAR frame.
        pixels: (N, 2) their observed image coordinates ``uv``.
        camera: the camera model the pixels come from.
        initial: starting values ``{"h_c", "h_l", "dx", "dy"}`` (defaults: the paper's rig).
        estimate_rotation: also fit a small camera rotation.
        floor_points: (M, 3) LiDAR returns on the floor, to fix ``H_L`` (see module doc).
        axes: optional 3x3 axis change from the paper camera frame into the camera model's
            frame (:data:`OPTICAL_FROM_BODY` for a pinhole camera).

    Returns:
        A :class:`CalibrationResult`.

    Raises:
        ValueError: on wrong shapes, non-finite input, or too few correspondences.
    """
    pts, pix = _check_correspondences(points, pixels, 6 if estimate_rotation else 3)
    init = _initial_values(initial)
    h_l = init["h_l"] if floor_points is None else _floor_height(floor_points)

    def unpack(x):
        rpy = tuple(x[3:6]) if estimate_rotation else (0.0, 0.0, 0.0)
        return dict(h_c=h_l + x[2], h_l=h_l, dx=x[0], dy=x[1], rpy=rpy)

    def residuals(x):
        p = unpack(x)
        e = Extrinsics.paper(p["h_c"], p["h_l"], p["dx"], p["dy"], p["rpy"])
        if axes is not None:
            a = torch.eye(4, dtype=torch.float64)
            a[:3, :3] = torch.as_tensor(axes, dtype=torch.float64)
            e = Extrinsics(a @ e.matrix)
        uv, _, _ = camera.project(e.apply(pts))
        return (uv - pix).reshape(-1).numpy()

    x0 = np.array([init["dx"], init["dy"], init["h_c"] - h_l] + ([0.0, 0.0, 0.0] if estimate_rotation else []))
    r0 = residuals(x0)
    sol = least_squares(residuals, x0, method="lm", x_scale="jac")
    p = unpack(sol.x)
    res = sol.fun.reshape(-1, 2)
    norms = np.linalg.norm(res, axis=1)
    return CalibrationResult(
        h_c=float(p["h_c"]),
        h_l=float(h_l),
        dx=float(p["dx"]),
        dy=float(p["dy"]),
        rpy=(float(p["rpy"][0]), float(p["rpy"][1]), float(p["rpy"][2])),
        rms_px=float(np.sqrt(np.mean(norms**2))),
        initial_rms_px=float(np.sqrt(np.mean(r0.reshape(-1, 2) ** 2 * 2))),
        residuals_px=norms,
        success=bool(sol.success),
        message=str(sol.message),
    )
