"""Convert recordings into the sequence format (``fusionnet-import``).

Formats: ``kitti_object`` (a split folder with image_2/, velodyne/, calib/), ``kitti_raw`` (a drive's
``image_02/data`` + ``velodyne_points/data`` with ``calib_cam_to_cam.txt`` and
``calib_velo_to_cam.txt`` in the date folder), ``nuscenes`` (the sample folder; every camera becomes
a frame with its own calibration), ``vlp16_sample``, and ``pcd`` (a folder of ``<stem>.pcd`` +
``<stem>.png|jpg`` pairs with a ``calib.json``: ``K``, ``width``, ``height``, ``lidar_to_camera`` 4x4,
optional ``dist``), ``rosbag`` (ROS 1 / ROS 2 bag with PointCloud2 + Image topics and a
calib.json). Frames that fail to read are skipped and listed (file and reason), never silently.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fusionnet.data.cloud import camera_from_calib, cloud_from_fields
from fusionnet.data.frame import Frame, read_image_rgb
from fusionnet.data.kitti import (
    kitti_camera_and_extrinsics,
    read_kitti_calib,
    read_kitti_object_frame,
    read_velodyne_bin,
)
from fusionnet.data.nuscenes import load_nuscenes_info, nuscenes_cameras, read_nuscenes_sample
from fusionnet.data.pcd import read_pcd
from fusionnet.data.rosbag import read_rosbag
from fusionnet.data.sequence import SequenceWriter
from fusionnet.data.vlp16_sample import read_vlp16_sample
from fusionnet.geometry.lidar import estimate_rings


@dataclass
class ImportReport:
    """What an import wrote and what it skipped (``(frame, reason)`` pairs)."""

    out: Path
    written: list[str] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)

    def summary(self) -> str:
        lines = [f"wrote {len(self.written)} frames to {self.out}"]
        lines += [f"  skipped {name}: {why}" for name, why in self.skipped]
        return "\n".join(lines)


def write_frames(
    frames: Iterable[tuple[str, Callable[[], Frame]]], out: str | Path, meta: dict, overwrite: bool = False
) -> ImportReport:
    """Write frames produced lazily by ``(name, loader)`` pairs, atomically; a frame whose loader (or
    conversion) raises anything is skipped and listed with the reason."""
    out = Path(out)
    report = ImportReport(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())) and not overwrite:
        raise FileExistsError(f"{out} exists and is not empty (pass --overwrite to replace it)")
    writer = None
    try:
        for name, load in frames:
            try:
                f = load()
                if writer is None:
                    writer = SequenceWriter(out, f.camera, f.extrinsics, {"ground_truth": False, **meta}, overwrite)
                writer.add(f.image, _lidar_arrays(f), np.eye(4), camera=f.camera, extrinsics=f.extrinsics, source=name)
            except Exception as e:  # any bad frame is skipped, whatever raised
                report.skipped.append((name, f"{type(e).__name__}: {e}"))
                continue
            report.written.append(name)
        if writer is None or not report.written:
            raise ValueError(f"no frame could be imported; problems: {report.skipped}")
    except BaseException:
        if writer is not None:
            writer.abort()
        raise
    writer.manifest["skipped"] = [{"frame": n, "reason": r} for n, r in report.skipped]
    writer.close()
    return report


def _lidar_arrays(f: Frame) -> dict[str, np.ndarray]:
    lidar = {"xyz": f.points.numpy().astype(np.float32)}
    if f.ring is not None:
        lidar["ring"] = f.ring.numpy().astype(np.int16)
    if f.intensity is not None:
        lidar["intensity"] = f.intensity.numpy().astype(np.float32)
    return lidar


def _with_scan_rings(read, *args):
    """A loader for an HDL-64E frame (no ring field): read it, then recover rings from the firing order."""

    def load():
        f = read(*args)
        f.ring = estimate_rings(f.points, 64, "scan")
        return f

    return load


def _kitti_object(src: Path):

    ids = sorted(p.stem for p in (src / "velodyne").glob("*.bin"))
    if not ids:
        raise FileNotFoundError(f"no velodyne/*.bin under {src}")

    return [(fid, _with_scan_rings(read_kitti_object_frame, src, fid)) for fid in ids]


def read_kitti_raw_frame(drive: str | Path, index: int, calib_dir: str | Path | None = None, cam: int = 2) -> Frame:
    """One frame of a KITTI raw drive (``<date>/<date>_drive_XXXX_sync``); calibration from the date folder."""
    drive = Path(drive)
    calib_dir = Path(calib_dir) if calib_dir else drive.parent
    name = f"{index:010d}"
    image = read_image_rgb(drive / f"image_{cam:02d}" / "data" / f"{name}.png")
    pts, refl = read_velodyne_bin(drive / "velodyne_points" / "data" / f"{name}.bin")
    c2c = read_kitti_calib(calib_dir / "calib_cam_to_cam.txt")
    v2c = read_kitti_calib(calib_dir / "calib_velo_to_cam.txt")
    calib = {
        "P2": c2c.get(f"P_rect_{cam:02d}"),
        "R0_rect": c2c.get("R_rect_00"),
        "Tr_velo_to_cam": v2c.get("Tr_velo_to_cam"),
    }
    calib = {k: v for k, v in calib.items() if v is not None}
    camera, ext = kitti_camera_and_extrinsics(
        calib, image.shape[1], image.shape[0], 2, str(calib_dir / "calib_*_to_cam.txt")
    )
    return Frame(pts, image, camera, ext, refl, None, f"kitti_raw_{name}")


def _kitti_raw(src: Path):
    files = sorted((src / "velodyne_points" / "data").glob("*.bin"))
    if not files:
        raise FileNotFoundError(f"no velodyne_points/data/*.bin under {src}")

    return [(p.stem, _with_scan_rings(read_kitti_raw_frame, src, int(p.stem))) for p in files]


def _nuscenes(src: Path):

    info, jpath = load_nuscenes_info(src)
    return [(cam, (lambda c=cam: read_nuscenes_sample(src, c))) for cam in nuscenes_cameras(info, jpath)]


def _vlp16(src: Path):

    return [("vlp16_sample", lambda: read_vlp16_sample(src))]


def read_pcd_pair(pcd: Path, image: Path, calib: dict) -> Frame:
    """A PCD cloud with its image and a ``calib.json`` dict (see module doc)."""
    pts, ring, inten = cloud_from_fields(read_pcd(pcd), str(pcd))
    img = read_image_rgb(image)
    cam, ext = camera_from_calib(calib, "calib.json")
    if img.shape[:2] != (cam.height, cam.width):
        raise ValueError(f"{image}: image is {img.shape[1]}x{img.shape[0]}, calib.json says {cam.width}x{cam.height}")
    return Frame(pts, img, cam, ext, inten, ring, pcd.stem)


def _pcd(src: Path):
    calib = _load_calib(src / "calib.json")
    out = []
    for pcd in sorted(src.glob("*.pcd")):
        imgs = [pcd.with_suffix(s) for s in (".png", ".jpg", ".jpeg") if pcd.with_suffix(s).is_file()]

        def load(p=pcd, im=imgs):
            if not im:
                raise FileNotFoundError(f"{p}: no image with the same name (.png/.jpg)")
            return read_pcd_pair(p, im[0], calib)

        out.append((pcd.name, load))
    if not out:
        raise FileNotFoundError(f"no *.pcd files in {src}")
    return out


def _load_calib(cpath: Path) -> dict:
    if not cpath.is_file():
        raise FileNotFoundError(f"calibration not found: {cpath} (K, width, height, lidar_to_camera)")
    try:
        calib = json.loads(cpath.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{cpath}: not valid JSON ({e})") from None
    camera_from_calib(calib, str(cpath))  # checked once, before any frame is read
    return calib


def _rosbag(src: Path, calib: str | None = None, cloud_topic: str | None = None, image_topic: str | None = None):

    cpath = Path(calib) if calib else src.parent / "calib.json"  # next to the bag (file or folder)
    return read_rosbag(src, _load_calib(cpath), cloud_topic, image_topic)


FORMATS = {
    "kitti_object": _kitti_object,
    "kitti_raw": _kitti_raw,
    "nuscenes": _nuscenes,
    "vlp16_sample": _vlp16,
    "pcd": _pcd,
    "rosbag": _rosbag,
}


def import_recording(fmt: str, src: str | Path, out: str | Path, overwrite: bool = False, **options) -> ImportReport:
    """Import ``src`` of format ``fmt`` into the sequence folder ``out`` (``options``: for ``rosbag``,
    ``calib`` (path to calib.json, default next to the bag), ``cloud_topic``, ``image_topic``)."""
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r}; known: {sorted(FORMATS)}")
    src = Path(src)
    if not src.exists():
        raise FileNotFoundError(f"source not found: {src}")
    meta = {"name": Path(out).name, "source_format": fmt, "source": str(src)}
    return write_frames(FORMATS[fmt](src, **options), out, meta, overwrite)
