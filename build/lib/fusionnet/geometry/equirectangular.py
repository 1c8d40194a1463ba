"""Equirectangular (longitude/latitude) camera, the paper's 360Fly (SPEC §2)."""

from __future__ import annotations

import math

import torch

from fusionnet.geometry.camera import CameraModel


def equirectangular_project(
    points: torch.Tensor,
    width: int,
    height: int,
    lon_range: tuple[float, float],
    lat_range: tuple[float, float],
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Project camera-frame points (x forward, y left, z up) to equirectangular pixels.

    ``alpha = asin(-z / r)`` (latitude, positive below the horizon), ``gamma = atan2(y, x)``;
    ``u = (gamma_max - gamma) / (gamma_max - gamma_min) * W``,
    ``v = (alpha - alpha_min) / (alpha_max - alpha_min) * H``.

    Args:
        points: (..., 3) camera-frame points.
        width, height: image size W, H.
        lon_range: ``(gamma_min, gamma_max)`` in radians.
        lat_range: ``(alpha_min, alpha_max)`` in radians (alpha positive below the horizon).

    Returns:
        ``uv`` (..., 2), range ``r`` (...), ``valid`` (...) bool. Points outside the longitude
        or latitude range, at the centre, or non-finite are invalid (never wrapped).

    Example:
        >>> uv, r, ok = equirectangular_project(torch.tensor([[1.0, 0.0, 0.0]]), 240, 180,
        ...     (-2 * math.pi / 3, 2 * math.pi / 3), (-math.pi / 2, math.pi / 2))
        >>> uv.tolist(), ok.tolist()
        ([[120.0, 90.0]], [True])
    """
    CameraModel._check(points)
    gmin, gmax = lon_range
    amin, amax = lat_range
    x, y, z = points.unbind(-1)
    rho = torch.hypot(x, y)
    r = torch.sqrt(rho * rho + z * z)
    alpha = torch.atan2(-z, rho)
    gamma = torch.atan2(y, x)
    u = (gmax - gamma) / (gmax - gmin) * width
    v = (alpha - amin) / (amax - amin) * height
    finite = torch.isfinite(points).all(-1)
    valid = finite & (r > 1e-9) & (u >= 0) & (u < width) & (v >= 0) & (v < height)
    return torch.stack((u, v), -1), r, valid


class EquirectangularCamera(CameraModel):
    """Equirectangular camera covering a longitude and a latitude range.

    Args:
        width, height: image size in pixels.
        lon_range_deg: ``(min, max)`` longitude, degrees, positive to the left; default
            240 degrees centred forward.
        lat_range_deg: ``(min, max)`` latitude, degrees, positive below the horizon; default
            the full 180 degrees. Row 0 is the top (``alpha_min``).
    """

    depth_kind = "range"
    pixel_centre_offset = 0.5

    def __init__(
        self,
        width: int = 1024,
        height: int = 512,
        lon_range_deg: tuple[float, float] = (-120.0, 120.0),
        lat_range_deg: tuple[float, float] = (-90.0, 90.0),
    ):
        if int(width) <= 0 or int(height) <= 0:
            raise ValueError(f"image size must be positive, got {width} x {height}")
        lo, hi = (float(a) for a in lon_range_deg)
        if not (-180.0 <= lo < hi <= 180.0):
            raise ValueError(f"lon_range_deg must satisfy -180 <= min < max <= 180, got {lon_range_deg}")
        alo, ahi = (float(a) for a in lat_range_deg)
        if not (-90.0 <= alo < ahi <= 90.0):
            raise ValueError(f"lat_range_deg must satisfy -90 <= min < max <= 90, got {lat_range_deg}")
        self.width, self.height = int(width), int(height)
        self.lon_range_deg = (lo, hi)
        self.lat_range_deg = (alo, ahi)

    @property
    def lon_range(self) -> tuple[float, float]:
        return math.radians(self.lon_range_deg[0]), math.radians(self.lon_range_deg[1])

    @property
    def lat_range(self) -> tuple[float, float]:
        return math.radians(self.lat_range_deg[0]), math.radians(self.lat_range_deg[1])

    def project(self, points):
        return equirectangular_project(points, self.width, self.height, self.lon_range, self.lat_range)

    def angles(self, uv: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Latitude ``alpha`` and longitude ``gamma`` (radians) of pixel coordinates (..., 2)."""
        gmin, gmax = self.lon_range
        amin, amax = self.lat_range
        gamma = gmax - uv[..., 0] / self.width * (gmax - gmin)
        alpha = amin + uv[..., 1] / self.height * (amax - amin)
        return alpha, gamma

    def pixel_ray(self, uv):
        if uv.shape[-1] != 2:
            raise ValueError(f"uv must have shape (..., 2), got {tuple(uv.shape)}")
        alpha, gamma = self.angles(uv)
        ca = torch.cos(alpha)
        return torch.stack((ca * torch.cos(gamma), ca * torch.sin(gamma), -torch.sin(alpha)), -1)

    def resized(self, width, height):
        return EquirectangularCamera(width, height, self.lon_range_deg, self.lat_range_deg)

    def __repr__(self) -> str:
        return f"EquirectangularCamera({self.width}x{self.height}, lon={self.lon_range_deg}, lat={self.lat_range_deg})"
