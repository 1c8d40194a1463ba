"""Convert recordings into the sequence format (``fusionnet-import``).

Formats: ``kitti_object`` (a split folder with image_2/, velodyne/, calib/), ``kitti_raw`` (a drive's
``image_02/data`` + ``velodyne_points/data`` with ``calib_cam_to_cam.txt`` and
``calib_velo_to_cam.txt`` in the date folder), ``nuscenes`` (the sample folder; every camera becomes
a frame with its own calibration), ``vlp16_sample``, and ``pcd`` (a folder of ``<stem>.pcd`` +
``<stem>.png|jpg`` pairs with a ``calib.json``: ``K``, ``width``, ``height``, ``lidar_to_camera`` 4x4,
optional ``dist``), ``rosbag`` (ROS 1 / ROS 2 bag with PointCloud2 + Image topics and a
calib.json), ``dgp`` (a TRI DGP scene folder or its ``scene_*.json``; see fusionnet.data.readers.dgp).
Frames that fail to read are skipped and listed (file and reason), never silently. The layouts are
documented in README.md ("Importing recordings").
"""

from __future__ import annotations

import errno
import inspect
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from fusionnet.data.frame import Frame, read_image_rgb
from fusionnet.data.readers.cloud import camera_from_calib, cloud_from_fields, read_json
from fusionnet.data.readers.dgp import read_dgp_scene
from fusionnet.data.readers.kitti import (
    kitti_camera_and_extrinsics,
    read_kitti_calib,
    read_kitti_object_frame,
    read_velodyne_bin,
)
from fusionnet.data.readers.nuscenes import load_nuscenes_info, nuscenes_cameras, read_nuscenes_sample
from fusionnet.data.readers.pcd import read_pcd
from fusionnet.data.readers.rosbag import read_rosbag
from fusionnet.data.readers.vlp16_sample import read_vlp16_sample
from fusionnet.data.sequence import SequenceWriter, camera_from_dict
from fusionnet.data.sources import rings_of
from fusionnet.geometry.extrinsics import Extrinsics
from fusionnet.geometry.lidar import NotRings
from fusionnet.progress import track


@dataclass
class ImportReport:
    """What an import wrote, what it skipped (``(frame, reason)`` pairs) and which frames were stored
    without rings because ``--rings auto`` found none."""

    out: Path
    written: list[str] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)
    resumed: list[str] = field(default_factory=list)
    ringless: list[str] = field(default_factory=list)  # `--rings auto` found no rings: stored without

    def summary(self) -> str:
        lines = [f"wrote {len(self.written)} frames to {self.out}"]
        if self.resumed:
            lines[0] += f" (and kept {len(self.resumed)} a killed import had written)"
        if self.ringless:
            lines.append(f"  {len(self.ringless)} frames have no rings (--rings auto found none): stored without a "
                         "ring field; the evaluation and fusionnet-fit hold out elevation bands")  # fmt: skip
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
    old = SequenceWriter.resumable(out)
    done = {str(e.get("source")) for e in old[1]["frames"]} if old is not None else set()
    try:
        for name, load in track(frames, "import"):
            if name in done:  # written by a killed import of the same recording: resumed after it
                report.resumed.append(name)
                continue
            try:
                f = load()
                if writer is None:
                    writer = SequenceWriter(out, f.camera, f.extrinsics, {"ground_truth": False, **meta}, overwrite,
                                            resume=bool(done))  # fmt: skip
                    if done and not writer.manifest["frames"]:  # another camera: the old frames are gone
                        raise ValueError(f"{out}: cannot resume (another camera); run again to start over")
                writer.add(f.image, _lidar_arrays(f), np.eye(4), camera=f.camera, extrinsics=f.extrinsics, source=name)
            except OSError as e:
                if e.errno in (errno.ENOSPC, errno.EROFS, errno.EDQUOT):  # the machine, not the frame
                    raise
                report.skipped.append((name, f"{type(e).__name__}: {e}"))
                continue
            except Exception as e:  # any bad frame is skipped, whatever raised
                report.skipped.append((name, f"{type(e).__name__}: {e}"))
                continue
            report.written.append(name)
            if getattr(f, "ringless", False):
                report.ringless.append(name)
        if writer is None and done and old is not None:  # every frame was written before the kill
            cam = camera_from_dict(old[1]["camera"], "progress")
            ext = Extrinsics(torch.tensor(old[1]["extrinsics"]["matrix"], dtype=torch.float64))
            writer = SequenceWriter(out, cam, ext, {"ground_truth": False, **meta}, overwrite, resume=True)
        if writer is None or not (report.written or report.resumed):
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


def _with_rings(read, rings: int | str | None, method: str, *args):
    """A loader for a frame without a ring field: read it, then estimate the rings (``scan``: from
    the firing order, KITTI's HDL-64E; ``elevation``: from the beam elevations; None: leave them
    to the evaluation's ``data.rings``)."""

    def load():
        f = read(*args)
        if f.ring is None and rings is not None:
            try:
                f.ring = rings_of(f, rings, method)
            except NotRings:  # `auto` on a LiDAR without rings: stored without (the hold-out and the
                if rings != "auto":  # fit use elevation bands)
                    raise
                f.ring = None
                f.ringless = True
        return f

    return load


def _kitti_object(src: Path, rings: int | str = 64):
    ids = sorted(p.stem for p in (src / "velodyne").glob("*.bin"))
    if not ids:
        raise FileNotFoundError(f"no velodyne/*.bin under {src}")
    return [(fid, _with_rings(read_kitti_object_frame, rings, "scan", src, fid)) for fid in ids]


OBJECT_CALIB_KEYS = ("P2", "R0_rect", "Tr_velo_to_cam")


def kitti_raw_calib(drive: Path, calib: str | Path | None = None, cam: int = 2) -> tuple[dict, str]:
    """A raw drive's calibration (``P2``, ``R0_rect``, ``Tr_velo_to_cam``) and where it was read:
    ``calib_cam_to_cam.txt`` + ``calib_velo_to_cam.txt`` in ``calib`` if given, else in the date
    folder above the drive (KITTI's layout), else in the drive folder; or a KITTI object calibration
    text (``P2``, ``R0_rect``, ``Tr_velo_to_cam``): ``calib`` itself, or the ``*.txt`` of a ``calib``
    folder (several must agree)."""
    tried = [Path(calib)] if calib else [drive.parent, drive]
    for d in tried:
        if (d / "calib_cam_to_cam.txt").is_file() and (d / "calib_velo_to_cam.txt").is_file():
            c2c = read_kitti_calib(d / "calib_cam_to_cam.txt")
            v2c = read_kitti_calib(d / "calib_velo_to_cam.txt")
            out = {"P2": c2c.get(f"P_rect_{cam:02d}"), "R0_rect": c2c.get("R_rect_00"),
                   "Tr_velo_to_cam": v2c.get("Tr_velo_to_cam")}  # fmt: skip
            return {k: v for k, v in out.items() if v is not None}, str(d / "calib_*_to_cam.txt")
    if calib:
        c = Path(calib)
        texts = [c] if c.is_file() else sorted(c.glob("*.txt")) if c.is_dir() else []
        found = [(t, read_kitti_calib(t)) for t in texts]
        found = [(t, kc) for t, kc in found if all(k in kc for k in ("P2", "Tr_velo_to_cam"))]
        if found:
            t0, first = found[0]
            for t, kc in found[1:]:
                if any(not np.array_equal(kc.get(k), first.get(k)) for k in OBJECT_CALIB_KEYS):
                    raise ValueError(f"KITTI object calibration texts in {c} disagree ({t0.name} vs {t.name}): "
                                     "pass --calib <one of them>")  # fmt: skip
            return {k: first[k] for k in OBJECT_CALIB_KEYS if k in first}, str(t0)
    raise FileNotFoundError(
        "KITTI raw calibration (calib_cam_to_cam.txt + calib_velo_to_cam.txt, or a KITTI object calibration "
        "text with P2 and Tr_velo_to_cam) not found; looked in "
        + ", ".join(str(d) for d in tried)
        + " (pass --calib <folder or file>)"
    )


def read_kitti_raw_frame(
    drive: str | Path, index: int, calib_dir: str | Path | None = None, cam: int = 2, calibration=None
) -> Frame:
    """One frame of a KITTI raw drive (``<date>/<date>_drive_XXXX_sync``); calibration: see
    :func:`kitti_raw_calib` (``calibration``: its result, read once for a whole drive)."""
    drive = Path(drive)
    calib, where = calibration if calibration is not None else kitti_raw_calib(drive, calib_dir, cam)
    name = f"{index:010d}"
    image = read_image_rgb(drive / f"image_{cam:02d}" / "data" / f"{name}.png")
    pts, refl = read_velodyne_bin(drive / "velodyne_points" / "data" / f"{name}.bin")
    camera, ext = kitti_camera_and_extrinsics(calib, image.shape[1], image.shape[0], 2, where)
    return Frame(pts, image, camera, ext, refl, None, f"kitti_raw_{name}")


def _kitti_raw(src: Path, rings: int | str = 64, calib: str | None = None):
    files = sorted((src / "velodyne_points" / "data").glob("*.bin"))
    if not files:
        raise FileNotFoundError(f"no velodyne_points/data/*.bin under {src}")
    cal = kitti_raw_calib(src, calib)  # read once: a missing one fails the import once, not every frame
    return [(p.stem, _with_rings(read_kitti_raw_frame, rings, "scan", src, int(p.stem), None, 2, cal))
            for p in files]  # fmt: skip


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


def _pcd(src: Path, rings: int | str | None = None, calib: str | None = None):
    calib_d = _load_calib(Path(calib) if calib else src / "calib.json")
    out = []
    for pcd in sorted(src.glob("*.pcd")):
        imgs = [pcd.with_suffix(s) for s in (".png", ".jpg", ".jpeg") if pcd.with_suffix(s).is_file()]

        def load(p=pcd, im=imgs):
            if not im:
                raise FileNotFoundError(f"{p}: no image with the same name (.png/.jpg)")
            return read_pcd_pair(p, im[0], calib_d)

        out.append((pcd.name, _with_rings(load, rings, "elevation")))
    if not out:
        raise FileNotFoundError(f"no *.pcd files in {src}")
    return out


def _load_calib(cpath: Path) -> dict:
    calib = read_json(cpath, "calibration (calib.json: K, width, height, lidar_to_camera)")
    camera_from_calib(calib, str(cpath))  # checked once, before any frame is read
    return calib


def _rosbag(
    src: Path,
    calib: str | None = None,
    cloud_topic: str | None = None,
    image_topic: str | None = None,
    rings: int | str | None = None,
):
    cpath = Path(calib) if calib else src.parent / "calib.json"  # next to the bag (file or folder)
    pairs = read_rosbag(src, _load_calib(cpath), cloud_topic, image_topic)
    return [(name, _with_rings(load, rings, "elevation")) for name, load in pairs]


def _dgp(src: Path, camera: str | None = None, lidar: str | None = None, rings: int | str | None = None):
    return [(name, _with_rings(load, rings, "elevation")) for name, load in read_dgp_scene(src, camera, lidar)]


FORMATS: dict[str, Callable[..., list]] = {
    "dgp": _dgp,
    "kitti_object": _kitti_object,
    "kitti_raw": _kitti_raw,
    "nuscenes": _nuscenes,
    "vlp16_sample": _vlp16,
    "pcd": _pcd,
    "rosbag": _rosbag,
}


def import_recording(fmt: str, src: str | Path, out: str | Path, overwrite: bool = False, **options) -> ImportReport:
    """Import ``src`` of format ``fmt`` into the sequence folder ``out``.

    Options (None = the default): ``rings`` (``auto`` or the sensor's beam count; kitti_object /
    kitti_raw: default 64, found from the firing order; pcd / rosbag / dgp clouds without a ring
    field: estimated from the beam elevations when given, else stored without rings, for
    ``data.rings`` of the evaluation to estimate), ``calib`` (kitti_raw: the folder of calib_*_to_cam.txt,
    default the date folder, then the drive folder; pcd / rosbag: the calib.json, default in the
    folder / next to the bag), for rosbag ``cloud_topic``, ``image_topic``, for dgp ``camera``,
    ``lidar`` (sensor names; default the first of each). An option the
    format does not take is an error.
    """
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r}; known: {sorted(FORMATS)}")
    accepted = inspect.signature(FORMATS[fmt]).parameters
    for k, v in list(options.items()):
        if v is None:
            del options[k]
        elif k not in accepted:
            raise ValueError(f"format {fmt!r} does not take option {k!r} (it takes {sorted(accepted)[1:]})")
    if "rings" in options and options["rings"] != "auto":
        try:
            options["rings"] = int(options["rings"])
        except ValueError:
            raise ValueError(f"rings must be 'auto' or a number of beams, got {options['rings']!r}") from None
    src = Path(src)
    if not src.exists():
        raise FileNotFoundError(f"source not found: {src}")
    meta = {"name": Path(out).name, "source_format": fmt, "source": str(src)}
    return write_frames(FORMATS[fmt](src, **options), out, meta, overwrite)
