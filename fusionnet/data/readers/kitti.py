"""KITTI object / raw readers: Velodyne ``.bin`` and calibration text files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from fusionnet.data.frame import Frame, read_image_rgb
from fusionnet.data.readers.cloud import read_text
from fusionnet.geometry.extrinsics import Extrinsics
from fusionnet.geometry.pinhole import PinholeCamera


def read_velodyne_bin(path: str | Path) -> tuple[torch.Tensor, torch.Tensor]:
    """Read a KITTI Velodyne scan (float32 little-endian, N x 4: x, y, z, reflectance).

    Returns:
        ``points`` (N, 3) float32 and ``reflectance`` (N,) float32.

    Raises:
        FileNotFoundError, or ValueError when the size is not a multiple of 16 bytes (truncated).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"velodyne scan not found: {path}")
    raw = np.fromfile(str(path), dtype="<f4")
    if raw.size % 4:
        raise ValueError(f"{path}: {raw.size * 4} bytes is not a whole number of 16-byte points (truncated file?)")
    pts = torch.from_numpy(raw.reshape(-1, 4).copy())
    return pts[:, :3].contiguous(), pts[:, 3].contiguous()


def write_velodyne_bin(path: str | Path, points: torch.Tensor, reflectance: torch.Tensor) -> None:
    """Write a KITTI Velodyne scan (float32 N x 4), the inverse of :func:`read_velodyne_bin`."""
    arr = torch.cat((points.reshape(-1, 3), reflectance.reshape(-1, 1)), 1).to(torch.float32).numpy()
    arr.astype("<f4").tofile(str(path))


def read_kitti_calib(path: str | Path) -> dict[str, np.ndarray]:
    """Parse a KITTI calibration text file (``KEY: v1 v2 ...`` per line) into float64 arrays.

    Handles the object format (``Tr_velo_to_cam``) and the raw ``calib_velo_to_cam.txt`` style
    (``R:`` and ``T:``), and ``R_rect_00`` as ``R0_rect``.
    """
    path = Path(path)
    out: dict[str, np.ndarray] = {}
    for n, line in enumerate(read_text(path, "calibration file").splitlines(), 1):
        if not line.strip() or ":" not in line:
            continue
        key, _, vals = line.partition(":")
        key = key.strip()
        try:
            arr = np.array([float(v) for v in vals.split()], dtype=np.float64)
        except ValueError:
            if key in ("calib_time",):
                continue
            raise ValueError(f"{path}:{n}: non-numeric value for {key!r}") from None
        out[key] = arr
    if "R_rect_00" in out and "R0_rect" not in out:
        out["R0_rect"] = out["R_rect_00"]
    if "Tr_velo_to_cam" not in out and out.get("R", np.empty(0)).size == 9 and out.get("T", np.empty(0)).size == 3:
        out["Tr_velo_to_cam"] = np.concatenate([np.c_[out["R"].reshape(3, 3), out["T"].reshape(3, 1)].ravel()])
    return out


def _need(calib: dict, key: str, size: int, path) -> np.ndarray:
    if key not in calib:
        raise ValueError(f"{path}: calibration key {key!r} missing (have {sorted(calib)})")
    v = calib[key]
    if v.size != size:
        raise ValueError(f"{path}: calibration key {key!r} has {v.size} values, expected {size}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{path}: calibration key {key!r} has non-finite values")
    return v


def kitti_camera_and_extrinsics(
    calib: dict[str, np.ndarray], width: int, height: int, cam: int = 2, path: str = "calib"
) -> tuple[PinholeCamera, Extrinsics]:
    """Split KITTI's ``P_cam · R0_rect · Tr_velo_to_cam`` into a pinhole camera and a rigid transform.

    ``P = K [I | b]`` with ``b = K^-1 P[:, 3]`` (the offset from camera 0), so the LiDAR -> camera
    extrinsic is ``[I | b] · R0_rect · Tr_velo_to_cam`` and intrinsics ``K = P[:, :3]``.
    """
    P = _need(calib, f"P{cam}", 12, path).reshape(3, 4)
    R0 = _need(calib, "R0_rect", 9, path).reshape(3, 3)
    Tr = _need(calib, "Tr_velo_to_cam", 12, path).reshape(3, 4)
    K = P[:, :3]
    if abs(np.linalg.det(K)) < 1e-9 * max(abs(K).max(), 1.0) ** 3 or K[2, 2] == 0:
        raise ValueError(f"{path}: P{cam}'s left 3 x 3 block is singular (not a camera matrix)")
    for name, R in (("R0_rect", R0), ("Tr_velo_to_cam", Tr[:, :3])):
        if np.abs(R @ R.T - np.eye(3)).max() > 1e-3 or abs(np.linalg.det(R) - 1) > 1e-3:
            raise ValueError(f"{path}: {name}'s rotation is not rigid (R R^T != I or det != 1)")
    b = np.linalg.solve(K, P[:, 3])
    m_b = np.eye(4)
    m_b[:3, 3] = b
    m_r = np.eye(4)
    m_r[:3, :3] = R0
    m_t = np.eye(4)
    m_t[:3, :] = Tr
    try:
        ext = Extrinsics(torch.from_numpy(m_b @ m_r @ m_t))
        return PinholeCamera(torch.from_numpy(K.copy()), width, height), ext
    except ValueError as e:  # the camera's own check (e.g. K not upper triangular): name the file and matrix
        raise ValueError(f"{path}: P{cam}: {e}") from None


def find_by_stem(folder: Path, stem: str, suffixes: tuple[str, ...]) -> Path:
    """``folder/<stem><suffix>``, or else the one file whose numeric stem has the same value
    (``0000000001.bin`` pairs with ``000001.txt``); a FileNotFoundError says what was looked for."""
    for suf in suffixes:
        if (folder / f"{stem}{suf}").is_file():
            return folder / f"{stem}{suf}"
    if stem.isdigit() and folder.is_dir():
        same = [p for suf in suffixes for p in folder.glob(f"*{suf}") if p.stem.isdigit() and int(p.stem) == int(stem)]
        if len(same) == 1:
            return same[0]
        if len(same) > 1:
            raise ValueError(f"{folder}: several files number {int(stem)}: {sorted(p.name for p in same)}")
    raise FileNotFoundError(
        f"not found: {folder}/{stem}{'|'.join(suffixes)} (nor a file numbered {int(stem) if stem.isdigit() else stem})"
    )


def read_kitti_object_frame(root: str | Path, frame: str = "000000", cam: int = 2) -> Frame:
    """Read one frame of a KITTI object split folder (``image_2/``, ``velodyne/``, ``calib/``).

    Args:
        root: the split folder (e.g. ``.../data/object/training``).
        frame: the six-digit frame id.
    """
    root = Path(root)
    image = read_image_rgb(find_by_stem(root / f"image_{cam}", frame, (".png", ".jpg")))
    pts, refl = read_velodyne_bin(find_by_stem(root / "velodyne", frame, (".bin",)))
    calib_path = find_by_stem(root / "calib", frame, (".txt",))
    camera, ext = kitti_camera_and_extrinsics(
        read_kitti_calib(calib_path), image.shape[1], image.shape[0], cam, str(calib_path)
    )
    return Frame(pts, image, camera, ext, intensity=refl, ring=None, name=f"kitti_{frame}")
