"""LiDAR points -> camera pixels -> sparse depth maps (SPEC §2), vectorised."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from fusionnet.geometry._checks import check_points
from fusionnet.geometry.camera import CameraModel
from fusionnet.geometry.extrinsics import Extrinsics


@dataclass
class ProjectedPoints:
    """Result of :func:`project_points` for N points (or B x N).

    Attributes:
        uv: (..., N, 2) continuous pixel coordinates.
        depth: (..., N) camera depth (range or z, per ``camera.depth_kind``).
        valid: (..., N) bool; False for non-finite points, points behind the camera or
            outside the field of view / image.
        row, col: (..., N) long pixel indices (meaningful where ``valid``).
    """

    uv: torch.Tensor
    depth: torch.Tensor
    valid: torch.Tensor
    row: torch.Tensor
    col: torch.Tensor


def project_points(points: torch.Tensor, camera: CameraModel, extrinsics: Extrinsics | None = None) -> ProjectedPoints:
    """Project LiDAR-frame points (..., N, 3) through ``extrinsics`` into ``camera``.

    Non-finite points (NaN/inf returns) are marked invalid, not raised on.
    """
    check_points(points)
    pc = extrinsics.apply(points) if extrinsics is not None else points
    uv, depth, valid = camera.project(pc)
    row, col = camera.pixel_index(uv)
    valid = valid & (row >= 0) & (row < camera.height) & (col >= 0) & (col < camera.width)
    valid = valid & torch.isfinite(depth) & (depth > 0)
    return ProjectedPoints(uv, depth, valid, row, col)


def splat_nearest(
    row: torch.Tensor, col: torch.Tensor, depth: torch.Tensor, valid: torch.Tensor, height: int, width: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Scatter depths into an image keeping the nearest per pixel.

    Args:
        row, col: (B, N) long pixel indices.
        depth: (B, N) depths.
        valid: (B, N) bool; invalid points are ignored.
        height, width: image size.

    Returns:
        ``depth_map`` (B, H, W) with 0 where no point landed, and ``index_map`` (B, H, W) long:
        the index in ``[0, N)`` of the point that won each pixel, -1 where none.
    """
    B, N = depth.shape
    dev, dt = depth.device, depth.dtype
    flat = (
        torch.arange(B, device=dev)[:, None] * (height * width)
        + row.clamp(0, height - 1) * width
        + col.clamp(0, width - 1)
    )
    flat = torch.where(valid, flat, torch.zeros_like(flat)).reshape(-1)
    d = torch.where(valid, depth, torch.full_like(depth, float("inf"))).reshape(-1)
    best = torch.full((B * height * width,), float("inf"), dtype=dt, device=dev)
    best = best.scatter_reduce(0, flat, d, reduce="amin", include_self=True)
    win = valid.reshape(-1) & (d == best[flat])
    pidx = torch.arange(N, device=dev).repeat(B)
    index = torch.full((B * height * width,), -1, dtype=torch.long, device=dev)
    index = index.scatter_reduce(0, flat[win], pidx[win], reduce="amax", include_self=True)
    best = torch.where(torch.isinf(best), torch.zeros_like(best), best)
    return best.view(B, height, width), index.view(B, height, width)


def project_to_depth_map(
    points: torch.Tensor,
    camera: CameraModel,
    extrinsics: Extrinsics | None = None,
    height: int | None = None,
    width: int | None = None,
    lengths: torch.Tensor | None = None,
    return_index: bool = False,
):
    """Sparse depth image of a LiDAR cloud (0 = no return; the nearest return wins a pixel).

    Args:
        points: (N, 3) or (B, N, 3) LiDAR-frame points. NaN/inf rows are dropped. Points behind
            the camera or outside its field of view are dropped, never wrapped.
        camera: the camera model; its resolution is used unless ``height``/``width`` are given,
            in which case the camera is resampled with :meth:`CameraModel.resized`.
        extrinsics: LiDAR -> camera transform (None: points already in the camera frame).
        height, width: output size H, W.
        lengths: (B,) number of real points per cloud when ``points`` is padded.
        return_index: also return the index map (same batch shape, long, -1 = empty).

    Returns:
        depth (H, W) or (B, H, W) in the points' dtype [, index map].
    """
    check_points(points)
    if points.ndim not in (2, 3):
        raise ValueError(f"points must have shape (N, 3) or (B, N, 3), got {tuple(points.shape)}")
    unbatched = points.ndim == 2
    if unbatched:
        points = points[None]
    if (height is None) != (width is None):
        raise ValueError("give both height and width, or neither")
    if height is not None and (height, width) != (camera.height, camera.width):
        camera = camera.resized(int(width), int(height))
    B, N, _ = points.shape
    proj = project_points(points, camera, extrinsics)
    valid = proj.valid
    if lengths is not None:
        lengths = torch.as_tensor(lengths, device=points.device)
        if lengths.shape != (B,):
            raise ValueError(f"lengths must have shape ({B},), got {tuple(lengths.shape)}")
        valid = valid & (torch.arange(N, device=points.device)[None] < lengths[:, None])
    depth, index = splat_nearest(proj.row, proj.col, proj.depth, valid, camera.height, camera.width)
    if unbatched:
        depth, index = depth[0], index[0]
    return (depth, index) if return_index else depth
