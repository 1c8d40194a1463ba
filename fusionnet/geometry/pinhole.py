"""Pinhole camera with optional Brown-Conrady distortion (OpenCV's k1, k2, p1, p2, k3)."""

from __future__ import annotations

from collections.abc import Sequence

import torch

from fusionnet.geometry.camera import CameraModel


def _distort(xn: torch.Tensor, yn: torch.Tensor, dist: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    k1, k2, p1, p2, k3 = dist.unbind(-1)
    r2 = xn * xn + yn * yn
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = xn * radial + 2 * p1 * xn * yn + p2 * (r2 + 2 * xn * xn)
    yd = yn * radial + p1 * (r2 + 2 * yn * yn) + 2 * p2 * xn * yn
    return xd, yd


def pinhole_project(
    points: torch.Tensor,
    K: torch.Tensor,
    width: int,
    height: int,
    dist: torch.Tensor | None = None,
    min_depth: float = 1e-3,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Project optical-frame points (x right, y down, z forward) with intrinsics ``K``.

    Args:
        points: (..., 3).
        K: (3, 3) intrinsic matrix.
        width, height: image size.
        dist: optional (5,) distortion ``(k1, k2, p1, p2, k3)``.
        min_depth: points with ``z <= min_depth`` are behind the camera and invalid.

    Returns:
        ``uv`` (..., 2) with pixel centres at integers, ``z`` (...), ``valid`` (...).

    Example:
        >>> K = torch.tensor([[100.0, 0, 50], [0, 100.0, 40], [0, 0, 1]])
        >>> uv, z, ok = pinhole_project(torch.tensor([[0.1, 0.0, 1.0], [0.0, 0.0, -1.0]]), K, 100, 80)
        >>> uv[0].tolist(), ok.tolist()
        ([60.0, 40.0], [True, False])
    """
    CameraModel._check(points)
    K = K.to(points)
    x, y, z = points.unbind(-1)
    front = z > min_depth
    zs = torch.where(front, z, torch.ones_like(z))
    xn, yn = x / zs, y / zs
    if dist is not None:
        xn, yn = _distort(xn, yn, dist.to(points))
    u = K[0, 0] * xn + K[0, 1] * yn + K[0, 2]
    v = K[1, 1] * yn + K[1, 2]
    finite = torch.isfinite(points).all(-1)
    inside = (u >= -0.5) & (u < width - 0.5) & (v >= -0.5) & (v < height - 0.5)
    return torch.stack((u, v), -1), z, finite & front & inside


class PinholeCamera(CameraModel):
    """Pinhole camera in the optical frame (x right, y down, z forward).

    Args:
        K: (3, 3) intrinsics (a 3x4 projection matrix is accepted when its last column is zero).
        width, height: image size.
        dist: optional OpenCV distortion coefficients, 4 or 5 values ``(k1, k2, p1, p2[, k3])``.
    """

    depth_kind = "z"
    pixel_centre_offset = 0.0

    def __init__(self, K, width: int, height: int, dist: Sequence[float] | torch.Tensor | None = None):
        K = torch.as_tensor(K, dtype=torch.float64)
        if K.shape == (3, 4):
            if not torch.allclose(K[:, 3], torch.zeros(3, dtype=K.dtype)):
                raise ValueError(
                    "a 3x4 projection matrix with a translation column is not an intrinsic "
                    "matrix; split it with fusionnet.data.readers.kitti (or K^-1 P[:, 3])"
                )
            K = K[:, :3]
        if K.shape != (3, 3):
            raise ValueError(f"K must be 3x3, got {tuple(K.shape)}")
        if not torch.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0 or K[2, 2] != 1 or K[1, 0] != 0:
            raise ValueError(f"K is not a valid intrinsic matrix: {K.tolist()}")
        if int(width) <= 0 or int(height) <= 0:
            raise ValueError(f"image size must be positive, got {width} x {height}")
        self.K = K
        self.width, self.height = int(width), int(height)
        if dist is not None:
            d = torch.as_tensor(dist, dtype=torch.float64).flatten()
            if d.numel() == 4:
                d = torch.cat((d, d.new_zeros(1)))
            if d.numel() != 5:
                raise ValueError(f"dist must have 4 or 5 coefficients, got {d.numel()}")
            dist = None if torch.all(d == 0) else d
        self.dist = dist

    def project(self, points):
        return pinhole_project(points, self.K, self.width, self.height, self.dist)

    def pixel_ray(self, uv):
        if uv.shape[-1] != 2:
            raise ValueError(f"uv must have shape (..., 2), got {tuple(uv.shape)}")
        K = self.K.to(uv)
        yd = (uv[..., 1] - K[1, 2]) / K[1, 1]
        xd = (uv[..., 0] - K[0, 2] - K[0, 1] * yd) / K[0, 0]
        xn, yn = xd, yd
        if self.dist is not None:
            d = self.dist.to(uv)
            for _ in range(20):  # fixed-point undistortion (as OpenCV's undistortPoints)
                k1, k2, p1, p2, k3 = d.unbind(-1)
                r2 = xn * xn + yn * yn
                radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
                dx = 2 * p1 * xn * yn + p2 * (r2 + 2 * xn * xn)
                dy = p1 * (r2 + 2 * yn * yn) + 2 * p2 * xn * yn
                xn = (xd - dx) / radial
                yn = (yd - dy) / radial
        return torch.stack((xn, yn, torch.ones_like(xn)), -1)

    def resized(self, width, height):
        sx, sy = width / self.width, height / self.height
        K = self.K.clone()
        K[0] *= sx
        K[1] *= sy
        # keep the pixel-centre convention: centre of pixel 0 stays at 0
        K[0, 2] = (self.K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (self.K[1, 2] + 0.5) * sy - 0.5
        return PinholeCamera(K, width, height, self.dist)

    def __repr__(self) -> str:
        return f"PinholeCamera({self.width}x{self.height}, K={self.K.tolist()})"
