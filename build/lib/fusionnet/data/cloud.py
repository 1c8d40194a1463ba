"""Helpers shared by the recording readers: point fields -> tensors, calib.json -> camera + extrinsics."""

from __future__ import annotations

import numpy as np
import torch

from fusionnet.geometry.extrinsics import Extrinsics
from fusionnet.geometry.pinhole import PinholeCamera


def cloud_from_fields(fields: dict[str, np.ndarray], where: str):
    """``(points (N, 3) float32, ring (N,) long | None, intensity (N,) float32 | None)`` from named
    per-point arrays (PCD fields, PointCloud2 fields); a missing x / y / z raises naming ``where``."""
    for c in ("x", "y", "z"):
        if c not in fields:
            raise ValueError(f"{where}: point cloud lacks field {c!r}")
    pts = torch.from_numpy(np.stack([fields["x"], fields["y"], fields["z"]], 1).astype(np.float32))
    ring = torch.from_numpy(fields["ring"].astype(np.int64)) if "ring" in fields else None
    inten = torch.from_numpy(fields["intensity"].astype(np.float32)) if "intensity" in fields else None
    return pts, ring, inten


def camera_from_calib(calib: dict) -> tuple[PinholeCamera, Extrinsics]:
    """A ``calib.json`` dict (``K``, ``width``, ``height``, ``lidar_to_camera`` 4x4, optional ``dist``)."""
    cam = PinholeCamera(
        torch.tensor(calib["K"], dtype=torch.float64), calib["width"], calib["height"], calib.get("dist")
    )
    return cam, Extrinsics(torch.tensor(calib["lidar_to_camera"], dtype=torch.float64))
