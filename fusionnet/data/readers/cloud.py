"""Helpers shared by the recording readers: JSON files and values checked (naming the file), point
fields -> tensors, quaternions, calib.json -> camera + extrinsics."""

from __future__ import annotations

import json
from contextlib import contextmanager
from pathlib import Path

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
    shapes = {c: np.shape(fields[c]) for c in ("x", "y", "z", "ring", "intensity") if c in fields}
    if len(set(shapes.values())) > 1 or len(shapes["x"]) != 1:
        raise ValueError(f"{where}: the point fields differ in length or are not one value a point ({shapes})")
    pts = torch.from_numpy(np.stack([fields["x"], fields["y"], fields["z"]], 1).astype(np.float32))
    ring = torch.from_numpy(fields["ring"].astype(np.int64)) if "ring" in fields else None
    inten = torch.from_numpy(fields["intensity"].astype(np.float32)) if "intensity" in fields else None
    return pts, ring, inten


MAX_TEXT_BYTES = 64 << 20  # manifests, calibration and metadata files are kilobytes


def read_text(path: Path, what: str = "text file") -> str:
    """The UTF-8 text of ``path``, size-bounded; a missing file is a FileNotFoundError, a file too
    large or not UTF-8 a ValueError, each naming the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} not found: {path}")
    if path.stat().st_size > MAX_TEXT_BYTES:
        raise ValueError(f"{path}: {path.stat().st_size / 1e6:.0f} MB is too large for a {what}")
    try:
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not a UTF-8 {what} (byte {e.start}: {e.reason})") from None


def read_json(path: Path, what: str = "JSON file"):
    """The parsed JSON of ``path``; a missing file is a FileNotFoundError and bytes that are not
    JSON (or not UTF-8) a ValueError, both naming the file."""
    text = read_text(path, what)
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from None


@contextmanager
def malformed(where: str):
    """Turn the errors that malformed JSON values raise deep inside numpy / torch (wrong types,
    ragged lists) into one ValueError naming ``where``."""
    try:
        yield
    except (TypeError, ValueError, KeyError, IndexError, AttributeError, OverflowError, RuntimeError) as e:
        msg = str(e)
        raise ValueError(msg if msg.startswith(where) else f"{where}: {type(e).__name__}: {msg}") from None


def quaternion_matrix(qw: float, qx: float, qy: float, qz: float) -> np.ndarray:
    """Rotation matrix of a (normalised) quaternion."""
    q = np.array([qw, qx, qy, qz], dtype=np.float64)
    norm = np.linalg.norm(q)
    if not np.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"rotation quaternion {q.tolist()} has no direction")
    w, x, y, z = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


CALIB_KEYS = ("K", "width", "height", "lidar_to_camera")


def camera_from_calib(calib, where: str = "calib.json") -> tuple[PinholeCamera, Extrinsics]:
    """A ``calib.json`` dict: ``K`` 3x3, ``width``, ``height`` (pixels), ``lidar_to_camera`` 4x4 (a
    point in the LiDAR frame -> the camera's optical frame, x right, y down, z forward), optional
    ``dist`` (OpenCV k1 k2 p1 p2 [k3]). Anything missing, of the wrong type or shape, or not a
    rigid transform is a ValueError naming ``where`` and the key."""
    if not isinstance(calib, dict):
        raise ValueError(f"{where}: expected a JSON object, got {type(calib).__name__}")
    for k in CALIB_KEYS:
        if k not in calib:
            raise ValueError(f"{where}: missing key {k!r} (a calib.json has {', '.join(CALIB_KEYS)}, optional dist)")
    for k in ("width", "height"):
        v = calib[k]
        if isinstance(v, bool) or not isinstance(v, int | float) or v != int(v) or v <= 0:
            raise ValueError(f"{where}: {k!r} must be a positive whole number of pixels, got {v!r:.80}")
    K = json_matrix(calib["K"], (3, 3), f"{where}: 'K'")
    T = json_matrix(calib["lidar_to_camera"], (4, 4), f"{where}: 'lidar_to_camera'")
    dist = calib.get("dist")
    if dist is not None:
        if not isinstance(dist, list) or len(dist) not in (4, 5):
            raise ValueError(f"{where}: 'dist' must be a list of 4 or 5 numbers (k1 k2 p1 p2 [k3]), got {dist!r:.80}")
        dist = json_matrix([dist], (1, len(dist)), f"{where}: 'dist'")[0]
    try:
        cam = PinholeCamera(torch.from_numpy(K), int(calib["width"]), int(calib["height"]), dist)
        return cam, Extrinsics(torch.from_numpy(T))
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None


def json_matrix(value, shape: tuple[int, int], where: str) -> np.ndarray:
    """``value`` (nested lists) as a finite float64 matrix of ``shape``, else a ValueError naming ``where``."""
    try:
        m = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{where} must be a numeric {shape[0]}x{shape[1]} matrix, got {value!r:.80}") from None
    if m.shape != shape:
        raise ValueError(f"{where} must be {shape[0]}x{shape[1]}, got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError(f"{where} has non-finite values")
    return m
