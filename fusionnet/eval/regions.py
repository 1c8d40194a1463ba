"""Image regions the free-space scores are split by."""

from __future__ import annotations

import torch

from fusionnet.data.frame import Frame
from fusionnet.geometry.lidar import LidarModel


def lidar_band(frame: Frame, lidar: LidarModel) -> torch.Tensor:
    """Pixels whose camera latitude lies within the LiDAR's vertical field of view (H, W) bool: where
    the densifiers have LiDAR data around them (below it, the floor is in the LiDAR's blind spot)."""
    rays = frame.camera.rays(torch.float32)
    lat = torch.rad2deg(torch.asin((-rays[..., 2]).clamp(-1, 1)))
    lo, hi = -max(lidar.elevations_deg), -min(lidar.elevations_deg)
    return (lat >= lo) & (lat <= hi)


def region_masks(frame: Frame, lidar: LidarModel, names=("image", "lidar_band")) -> dict[str, torch.Tensor]:
    """The named regions of a frame as (H, W) bool masks: ``image`` (every pixel), ``lidar_band``."""
    H, W = frame.camera.height, frame.camera.width
    make = {
        "image": lambda: torch.ones(H, W, dtype=torch.bool),
        "lidar_band": lambda: lidar_band(frame, lidar),
    }
    unknown = set(names) - set(make)
    if unknown:
        raise ValueError(f"unknown region(s) {sorted(unknown)}; known: {sorted(make)}")
    return {n: make[n]() for n in names}
