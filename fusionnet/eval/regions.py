"""Image regions the free-space scores are split by, from the frame's ground-truth range and the
LiDAR's geometry (each pixel's 3D point seen from the LiDAR):

* ``image``: every pixel;
* ``blind_spot``: points below the LiDAR's lowest beam (no return can reach them: near the robot,
  the floor inside the blind-spot radius and whatever low object stands on it);
* ``lidar_band``: points within the beams' elevation range, at most ``far`` (20 m) away;
* ``beyond``: the rest: farther than ``far``, above the top beam, or no ground truth (sky).

``blind_spot``, ``lidar_band`` and ``beyond`` partition the image.
"""

from __future__ import annotations

import torch

from fusionnet.data.frame import Frame
from fusionnet.geometry.lidar import LidarModel

REGIONS = ("image", "blind_spot", "lidar_band", "beyond")


def lidar_view(frame: Frame) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per pixel (H, W): elevation (degrees, up positive) and horizontal distance (m) of its
    ground-truth point seen from the LiDAR, and whether it has ground truth."""
    if frame.gt_range is None:
        raise ValueError(f"{frame.name}: regions need the ground-truth range")
    rays = frame.camera.rays(torch.float64)  # (H, W, 3) unit rays in the camera frame
    rng = frame.gt_range.double()
    p_cam = rays * rng[..., None]
    m = torch.linalg.inv(frame.extrinsics.matrix.double())  # camera -> LiDAR
    p = p_cam @ m[:3, :3].T + m[:3, 3]
    horiz = torch.hypot(p[..., 0], p[..., 1])
    elev = torch.rad2deg(torch.atan2(p[..., 2], horiz))
    return elev, horiz, rng > 0


def region_masks(
    frame: Frame, lidar: LidarModel, names=REGIONS, far: float = 20.0, margin_deg: float = 0.5
) -> dict[str, torch.Tensor]:
    """The named regions of a frame as (H, W) bool masks (see the module doc).

    Args:
        margin_deg: a point within this much of the lowest beam counts as in the band (beam
            divergence and vibration).
    """
    unknown = set(names) - set(REGIONS)
    if unknown:
        raise ValueError(f"unknown region(s) {sorted(unknown)}; known: {list(REGIONS)}")
    elev, horiz, valid = lidar_view(frame)
    lo, hi = min(lidar.elevations_deg), max(lidar.elevations_deg)
    blind = valid & (elev < lo - margin_deg)
    band = valid & ~blind & (elev <= hi + margin_deg) & (horiz <= far)
    make = {
        "image": lambda: torch.ones_like(valid),
        "blind_spot": lambda: blind,
        "lidar_band": lambda: band,
        "beyond": lambda: ~(blind | band),
    }
    return {n: make[n]() for n in names}
