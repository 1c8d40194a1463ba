"""nuScenes sample reader (LIDAR_TOP ``.pcd.bin`` + the cameras' JSON calibration)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from fusionnet.data.frame import Frame, read_image_rgb
from fusionnet.geometry.extrinsics import Extrinsics
from fusionnet.geometry.pinhole import PinholeCamera

NUSC_FROM_OURS = np.array([[0.0, -1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0, 0, 0, 1.0]])
"""nuScenes' LiDAR axes are x right, y forward, z up; ours are x forward, y left, z up."""


def read_nuscenes_lidar(path: str | Path, n_features: int = 5) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Read ``.pcd.bin`` (float32 x5: x, y, z, intensity, ring) into our axes.

    Returns:
        points (N, 3) float32 in our LiDAR frame, intensity (N,), ring (N,) long.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"LiDAR file not found: {path}")
    raw = np.fromfile(str(path), dtype="<f4")
    if raw.size % n_features:
        raise ValueError(f"{path}: {raw.size} floats is not a multiple of {n_features} (truncated?)")
    raw = raw.reshape(-1, n_features)
    pts = np.stack([raw[:, 1], -raw[:, 0], raw[:, 2]], 1)
    return (
        torch.from_numpy(pts.copy()),
        torch.from_numpy(raw[:, 3].copy()),
        torch.from_numpy(raw[:, 4].astype(np.int64)),
    )


def read_nuscenes_sample(root: str | Path, camera: str = "CAM_FRONT") -> Frame:
    """Read the sample folder (``demo/data/nuscenes/*`` and ``derived/calib_and_boxes.json``)."""
    root = Path(root)
    jpath = root / "derived" / "calib_and_boxes.json"
    if not jpath.is_file():
        raise FileNotFoundError(f"calibration JSON not found: {jpath}")
    try:
        info = json.loads(jpath.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{jpath}: not valid JSON ({e})") from None
    images = info.get("images", {})
    if camera not in images:
        raise ValueError(f"{jpath}: no camera {camera!r} (have {sorted(images)})")
    cam = images[camera]
    for k in ("cam2img", "lidar2cam", "img_path"):
        if k not in cam:
            raise ValueError(f"{jpath}: camera {camera!r} lacks calibration key {k!r}")
    data = root / "demo" / "data" / "nuscenes"
    pts, inten, ring = read_nuscenes_lidar(data / Path(info["lidar_points"]["lidar_path"]).name)
    image = read_image_rgb(data / Path(cam["img_path"]).name)
    ext = Extrinsics(torch.tensor(np.asarray(cam["lidar2cam"], dtype=np.float64) @ NUSC_FROM_OURS))
    K = torch.tensor(np.asarray(cam["cam2img"], dtype=np.float64))
    return Frame(
        pts,
        image,
        PinholeCamera(K, image.shape[1], image.shape[0]),
        ext,
        intensity=inten,
        ring=ring,
        name=f"nuscenes_{camera}",
    )
