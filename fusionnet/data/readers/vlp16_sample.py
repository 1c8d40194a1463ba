"""The VLP-16 + 1280x720 camera sample frame (``shared/data/vlp16_camera_1frame``)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import torch

from fusionnet.data.frame import Frame, read_image_rgb
from fusionnet.data.readers.cloud import read_text
from fusionnet.data.readers.pcd import read_pcd
from fusionnet.geometry.calibration import OPTICAL_FROM_BODY
from fusionnet.geometry.extrinsics import Extrinsics
from fusionnet.geometry.pinhole import PinholeCamera


def read_matrix_text(path: str | Path, keys: dict[str, int]) -> dict[str, np.ndarray]:
    """Parse ``KEY: v1 v2 ...`` lines (comments with #) and check each key's value count."""
    path = Path(path)
    found = {}
    for line in read_text(path, "calibration file").splitlines():
        line = line.split("#", 1)[0].strip()
        m = re.match(r"^(\w+)\s*:\s*(.*)$", line)
        if m:
            try:
                found[m.group(1)] = np.array([float(v) for v in m.group(2).split()])
            except ValueError:
                raise ValueError(f"{path}: non-numeric value for {m.group(1)!r}") from None
    for k, size in keys.items():
        if k not in found:
            raise ValueError(f"{path}: calibration key {k!r} missing (have {sorted(found)})")
        if found[k].size != size:
            raise ValueError(f"{path}: calibration key {k!r} has {found[k].size} values, expected {size}")
        if not np.isfinite(found[k]).all():
            raise ValueError(f"{path}: calibration key {k!r} holds a non-finite value (nan or inf)")
    return found


def read_vlp16_sample(root: str | Path) -> Frame:
    """Read the sample: PCD with ring, the JPEG, and the transcribed calibration.

    The calibration maps a LiDAR point to the optical frame as ``Rlc · (-y, -z, x) + Tlc`` and
    projects with ``Mc`` (no distortion).
    """
    root = Path(root)
    pcds = sorted(root.glob("*.pcd"))
    if not pcds:
        raise FileNotFoundError(f"no .pcd file in {root}")
    cloud = read_pcd(pcds[0])
    for f in ("x", "y", "z"):
        if f not in cloud:
            raise ValueError(f"{pcds[0]}: PCD lacks field {f!r}")
    pts = torch.from_numpy(np.stack([cloud["x"], cloud["y"], cloud["z"]], 1).astype(np.float32))
    image = read_image_rgb(root / "frame0.jpg")
    cal = read_matrix_text(
        root / "derived" / "calib_transcribed_from_Lidar_camera_m.txt", {"Mc": 12, "Rlc": 9, "Tlc": 3}
    )
    mc = cal["Mc"].reshape(3, 4)
    m = np.eye(4)
    m[:3, :3] = cal["Rlc"].reshape(3, 3)
    m[:3, 3] = cal["Tlc"]
    a = np.eye(4)
    a[:3, :3] = np.array(OPTICAL_FROM_BODY)
    where = root / "derived" / "calib_transcribed_from_Lidar_camera_m.txt"
    try:
        ext = Extrinsics(torch.from_numpy(m @ a))
        cam = PinholeCamera(torch.from_numpy(mc), image.shape[1], image.shape[0])
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None
    ring = torch.from_numpy(cloud["ring"].astype(np.int64)) if "ring" in cloud else None
    inten = torch.from_numpy(cloud["intensity"].astype(np.float32)) if "intensity" in cloud else None
    return Frame(pts, image, cam, ext, intensity=inten, ring=ring, name="vlp16_sample")
