"""nuScenes sample reader (LIDAR_TOP ``.pcd.bin`` + the cameras' JSON calibration)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from fusionnet.data.frame import Frame, read_image_rgb
from fusionnet.data.readers.cloud import json_matrix, read_json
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


def _file_name(value, where: str) -> str:
    if not isinstance(value, str) or not Path(value).name:
        raise ValueError(f"{where}: expected a file path, got {value!r:.80}")
    return Path(value).name


def nuscenes_cameras(info, jpath: Path) -> dict[str, dict]:
    """The ``images`` object of ``calib_and_boxes.json``, checked: camera name -> its object."""
    if not isinstance(info, dict):
        raise ValueError(f"{jpath}: expected a JSON object at the top, got {type(info).__name__}")
    images = info.get("images")
    if not isinstance(images, dict) or not all(isinstance(v, dict) for v in images.values()):
        raise ValueError(f"{jpath}: 'images' must be an object of camera objects")
    return images


def load_nuscenes_info(root: Path) -> tuple[dict, Path]:
    jpath = root / "derived" / "calib_and_boxes.json"
    info = read_json(jpath, "calibration JSON")
    nuscenes_cameras(info, jpath)
    return info, jpath


def read_nuscenes_sample(root: str | Path, camera: str = "CAM_FRONT") -> Frame:
    """Read the sample folder (``demo/data/nuscenes/*`` and ``derived/calib_and_boxes.json``).

    Raises:
        FileNotFoundError for a missing file; ValueError naming the JSON file and the key for a
        missing camera or key, or a value of the wrong type or shape.
    """
    root = Path(root)
    info, jpath = load_nuscenes_info(root)
    images = nuscenes_cameras(info, jpath)
    if camera not in images:
        raise ValueError(f"{jpath}: no camera {camera!r} (have {sorted(images)})")
    cam = images[camera]
    for k in ("cam2img", "lidar2cam", "img_path"):
        if k not in cam:
            raise ValueError(f"{jpath}: camera {camera!r} lacks calibration key {k!r}")
    lidar = info.get("lidar_points")
    if not isinstance(lidar, dict) or "lidar_path" not in lidar:
        raise ValueError(f"{jpath}: 'lidar_points' must be an object with 'lidar_path'")
    where = f"{jpath}: images.{camera}"
    lidar2cam = json_matrix(cam["lidar2cam"], (4, 4), f"{where}.lidar2cam")
    K = torch.tensor(json_matrix(cam["cam2img"], (3, 3), f"{where}.cam2img"))
    data = root / "demo" / "data" / "nuscenes"
    pts, inten, ring = read_nuscenes_lidar(data / _file_name(lidar["lidar_path"], f"{jpath}: lidar_points.lidar_path"))
    image = read_image_rgb(data / _file_name(cam["img_path"], f"{where}.img_path"))
    try:
        ext = Extrinsics(torch.tensor(lidar2cam @ NUSC_FROM_OURS))
        pinhole = PinholeCamera(K, image.shape[1], image.shape[0])
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None
    return Frame(
        pts,
        image,
        pinhole,
        ext,
        intensity=inten,
        ring=ring,
        name=f"nuscenes_{camera}",
    )
