"""On-disk sequence format shared by the built-in scenarios and imported recordings.

A sequence is a folder::

    manifest.json         sensors, calibration, and one entry per frame (times, poses, files)
    images/000000.png     RGB camera frame paired with the sweep
    lidar/000000.npz      the sweep: d, beta, gamma (LiDAR polar, SPEC §1), intensity, ring, t
                          (firing time), optionally label; or xyz for recordings without polar data
    gt/000000.npz         optional ground truth: range (camera range per pixel, 0 = none),
                          label (semantic ids, fusionnet.data.sim.scene.LABELS), free (bool)

Poses are 4x4 world-from-LiDAR matrices at the sweep time (``pose``) and at the camera frame
time (``camera_pose``).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import torch

from fusionnet.data.budget import cloud_bytes, image_bytes, load_npz
from fusionnet.data.frame import Frame, read_image_rgb
from fusionnet.data.partials import PROGRESS, STALE, _alive, named, remove_stale
from fusionnet.data.readers.cloud import json_matrix, malformed, read_json
from fusionnet.geometry.camera import CameraModel
from fusionnet.geometry.equirectangular import EquirectangularCamera
from fusionnet.geometry.extrinsics import Extrinsics
from fusionnet.geometry.lidar import polar_to_cartesian
from fusionnet.geometry.pinhole import PinholeCamera

FORMAT = "fusionnet-sequence"
VERSION = 1


def camera_to_dict(cam: CameraModel) -> dict:
    if isinstance(cam, EquirectangularCamera):
        return {
            "model": "equirectangular",
            "width": cam.width,
            "height": cam.height,
            "lon_range_deg": list(cam.lon_range_deg),
            "lat_range_deg": list(cam.lat_range_deg),
        }
    if isinstance(cam, PinholeCamera):
        return {
            "model": "pinhole",
            "width": cam.width,
            "height": cam.height,
            "K": cam.K.tolist(),
            "dist": None if cam.dist is None else cam.dist.tolist(),
        }
    raise ValueError(f"cannot serialise camera {type(cam).__name__}")


def camera_from_dict(d: dict, where: str = "manifest") -> CameraModel:
    """The camera of a manifest entry; a malformed one is a ValueError naming ``where``."""
    _need(d, ("model", "width", "height"), f"{where}: camera")
    with malformed(f"{where}: camera"):
        return _camera_from_dict(d, where)


def _camera_from_dict(d: dict, where: str) -> CameraModel:
    if d["model"] == "equirectangular":
        return EquirectangularCamera(
            d["width"],
            d["height"],
            tuple(d.get("lon_range_deg", (-120, 120))),
            tuple(d.get("lat_range_deg", (-90, 90))),
        )
    if d["model"] == "pinhole":
        _need(d, ("K",), f"{where}: camera")
        return PinholeCamera(torch.tensor(d["K"], dtype=torch.float64), d["width"], d["height"], d.get("dist"))
    raise ValueError(f"{where}: unknown camera model {d['model']!r}")


def _need(d: dict, keys, where: str) -> None:
    if not isinstance(d, dict):
        raise ValueError(f"{where}: expected an object, got {type(d).__name__}")
    for k in keys:
        if k not in d:
            raise ValueError(f"{where}: missing key {k!r}")


class Sequence:
    """A sequence folder opened for reading (frames load lazily).

    Raises:
        FileNotFoundError: no manifest. ValueError: malformed manifest (names the key).
    """

    def __init__(self, root: str | Path):
        self.root = Path(root)
        mpath = self.root / "manifest.json"
        if not mpath.is_file():
            raise FileNotFoundError(f"not a sequence folder (no manifest.json): {self.root}")
        m = read_json(mpath, "manifest")
        _need(m, ("format", "camera", "extrinsics", "frames"), str(mpath))
        if m["format"] != FORMAT:
            raise ValueError(f"{mpath}: format is {m['format']!r}, expected {FORMAT!r}")
        self.manifest = m
        self.camera = camera_from_dict(m["camera"], str(mpath))
        self.extrinsics = _extrinsics(m["extrinsics"], f"{mpath}: extrinsics")
        if not isinstance(m["frames"], list):
            raise ValueError(f"{mpath}: 'frames' must be a list, got {type(m['frames']).__name__}")
        for i, f in enumerate(m["frames"]):
            _check_frame_entry(f, f"{mpath}: frames[{i}]")
        self.name = str(m.get("name", self.root.name))
        if not isinstance(m.get("rig") or {}, dict):
            raise ValueError(f"{mpath}: 'rig' must be an object with h_l (and h_c)")
        with malformed(f"{mpath}: rig"):
            self.rig_heights()
        for i, f in enumerate(m["frames"]):  # per-frame calibrations checked now, naming the file
            if "camera" in f:
                self.camera_of(i)
            if "extrinsics" in f:
                self.extrinsics_of(i)

    def __len__(self) -> int:
        return len(self.manifest["frames"])

    def camera_of(self, i: int) -> CameraModel:
        """The frame's camera: a per-frame ``camera`` entry (recordings with several calibrations,
        e.g. KITTI object frames or the six nuScenes cameras) or the sequence's."""
        f = self.manifest["frames"][i]
        where = f"{self.root / 'manifest.json'}: frames[{i}].camera"
        return camera_from_dict(f["camera"], where) if "camera" in f else self.camera

    def extrinsics_of(self, i: int) -> Extrinsics:
        f = self.manifest["frames"][i]
        if "extrinsics" in f:
            return _extrinsics(f["extrinsics"], f"{self.root / 'manifest.json'}: frames[{i}].extrinsics")
        return self.extrinsics

    def __getitem__(self, i: int) -> Frame:
        return self.load(i)

    def load(self, i: int) -> Frame:
        if not -len(self) <= i < len(self):
            raise IndexError(f"frame {i} out of range for {len(self)} frames")
        f = self.manifest["frames"][i]
        rgb = read_image_rgb(self.root / f["image"])
        cam = self.camera_of(i)
        if rgb.shape[:2] != (cam.height, cam.width):
            raise ValueError(
                f"{self.root / f['image']}: image is {rgb.shape[1]}x{rgb.shape[0]}, "
                f"camera says {cam.width}x{cam.height}"
            )
        pts, opt = _lidar_from_npz(self.root / f["lidar"])
        gt = _load_npz(self.root / f["gt"], image_bytes(cam.width * cam.height), GT_KEYS) if f.get("gt") else {}
        for key, arr in gt.items():
            if arr.shape != (cam.height, cam.width) or arr.dtype.kind not in "fiub":
                raise ValueError(
                    f"{self.root / f['gt']}: ground truth {key!r} is {arr.shape} {arr.dtype}, expected "
                    f"{(cam.height, cam.width)} numbers (the camera's size)"
                )
        h_l, h_c = self.rig_heights()
        return Frame(
            points=pts,
            rgb=rgb,
            camera=cam,
            extrinsics=self.extrinsics_of(i),
            intensity=opt["intensity"],
            ring=None if opt["ring"] is None else opt["ring"].long(),
            name=self.frame_name(i),
            index=i % len(self),
            times=opt["t"],
            lidar_label=opt["label"],
            gt_range=torch.from_numpy(gt["range"]).float() if "range" in gt else None,
            gt_label=torch.from_numpy(gt["label"]) if "label" in gt else None,
            gt_free=torch.from_numpy(gt["free"]).bool() if "free" in gt else None,
            gt_instance=torch.from_numpy(gt["instance"]).long() if "instance" in gt else None,
            lidar_instance=None if opt["instance"] is None else opt["instance"].long(),
            pose=np.asarray(f["pose"], dtype=np.float64),
            camera_pose=np.asarray(f.get("camera_pose", f["pose"]), dtype=np.float64),
            lidar_time=float(f.get("lidar_time", 0.0)),
            camera_time=float(f.get("camera_time", 0.0)),
            h_l=h_l,
            h_c=h_c,
        )

    def frame_name(self, i: int) -> str:
        """The name of frame ``i`` (``<sequence>_<index>``), known without loading it."""
        return f"{self.name}_{i % len(self):03d}"

    def rig_heights(self) -> tuple[float | None, float | None]:
        """``(h_l, h_c)`` from the manifest's ``rig`` (None when the recording does not say)."""
        rig = self.manifest.get("rig") or {}
        if "h_l" not in rig:
            return None, None
        h_l = float(rig["h_l"])
        return h_l, float(rig.get("h_c", h_l + float(self.extrinsics.camera_centre[2])))

    def frames(self, require_ground_truth: bool = False) -> list[Frame]:
        """Every frame, loaded; with ``require_ground_truth`` a frame without gt/*.npz is an error."""
        out = [self.load(i) for i in range(len(self))]
        for f in out:
            if require_ground_truth and not f.has_ground_truth:
                raise ValueError(f"{self.root}: frame {f.index} has no ground truth (gt/*.npz)")
        return out


def _extrinsics(d, where: str) -> Extrinsics:
    _need(d, ("matrix",), where)
    with malformed(where):
        return Extrinsics(torch.from_numpy(json_matrix(d["matrix"], (4, 4), f"{where}.matrix")))


def _check_frame_entry(f, where: str) -> None:
    _need(f, ("image", "lidar", "pose"), where)
    for key in ("image", "lidar", "gt"):
        if (key != "gt" or f.get(key) is not None) and (not isinstance(f.get(key), str) or not f[key]):
            raise ValueError(f"{where}.{key} must be a file name, got {f[key]!r:.80}")
    for key in ("pose", "camera_pose"):
        if key in f:
            json_matrix(f[key], (4, 4), f"{where}.{key}")
    for key in ("lidar_time", "camera_time"):
        v = f.get(key, 0.0)
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
            raise ValueError(f"{where}.{key} must be a number of seconds, got {v!r:.80}")


GT_KEYS = ("range", "label", "free", "instance")
LIDAR_KEYS = ("xyz", "d", "beta", "gamma", "ring", "t", "intensity", "label", "instance")


def _lidar_from_npz(path: Path) -> tuple[torch.Tensor, dict[str, torch.Tensor | None]]:
    """Points (N, 3) and the optional per-point arrays of a lidar/*.npz, schema-checked."""
    lid = _load_npz(path, cloud_bytes(), LIDAR_KEYS)
    keys = ("xyz",) if "xyz" in lid else ("d", "beta", "gamma")
    for k in keys:
        if k not in lid:
            raise ValueError(f"{path}: missing array {k!r} (or 'xyz')")
        if lid[k].dtype.kind not in "fiu":
            raise ValueError(f"{path}: array {k!r} has dtype {lid[k].dtype}, expected numbers")
    if "xyz" in lid:
        if lid["xyz"].ndim != 2 or lid["xyz"].shape[1] != 3:
            raise ValueError(f"{path}: 'xyz' has shape {lid['xyz'].shape}, expected (N, 3)")
        pts = torch.from_numpy(lid["xyz"].astype(np.float32))
    else:
        if not lid["d"].ndim == 1 or not lid["d"].shape == lid["beta"].shape == lid["gamma"].shape:
            raise ValueError(f"{path}: 'd', 'beta', 'gamma' must be (N,) arrays of one length")
        pts = polar_to_cartesian(*(torch.from_numpy(lid[k].astype(np.float32)) for k in keys))
    opt: dict[str, torch.Tensor | None] = {}
    for k in ("ring", "t", "intensity", "label", "instance"):
        if k in lid and (lid[k].shape != (len(pts),) or lid[k].dtype.kind not in "fiub"):
            shape = f"{lid[k].shape} {lid[k].dtype}"
            raise ValueError(f"{path}: array {k!r} is {shape}, expected ({len(pts)},) numbers")
        opt[k] = torch.from_numpy(lid[k]) if k in lid else None
    return pts, opt


def _load_npz(path: Path, max_bytes: int, keys: tuple[str, ...]) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise FileNotFoundError(f"missing file: {path}")
    return load_npz(path, max_bytes, keys)


def save_npz(path: Path, arrays: dict) -> None:
    """``np.savez_compressed`` whose OSError (a full disk) names the file."""
    try:
        np.savez_compressed(path, **arrays)
    except OSError as e:
        raise named(e, path) from e


class SequenceWriter:
    """Writes a sequence folder frame by frame, atomically: frames go to a hidden temporary folder
    beside ``root`` and :meth:`close` writes the manifest there and renames it into place, so a run
    killed midway leaves either the old complete sequence or nothing (plus the hidden folder, with
    the frames written so far in its ``progress.json``). With ``resume`` a writer continues the
    hidden folder a killed writer of the same ``root``, camera and extrinsics left; otherwise such
    folders are removed.

    Raises:
        FileExistsError: ``root`` exists and is not empty, unless ``overwrite`` (then :meth:`close`
            replaces it whole: no stale file of the old sequence survives).
    """

    def __init__(
        self,
        root: str | Path,
        camera: CameraModel,
        extrinsics: Extrinsics,
        meta: dict | None = None,
        overwrite: bool = False,
        resume: bool = False,
    ):
        self.root = Path(root)
        if self.root.exists() and (not self.root.is_dir() or any(self.root.iterdir())) and not overwrite:
            raise FileExistsError(f"{self.root} exists and is not empty (pass overwrite=true to replace it)")
        self.root.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = self.root.parent / f".{self.root.name}.partial-{os.getpid()}"
        self.manifest = {
            "format": FORMAT,
            "version": VERSION,
            "camera": camera_to_dict(camera),
            "extrinsics": {"matrix": extrinsics.matrix.tolist()},
            "frames": [],
            **(meta or {}),
        }
        old = SequenceWriter.resumable(self.root) if resume else None
        if old is not None and {k: old[1].get(k) for k in ("camera", "extrinsics")} == {
            k: json.loads(json.dumps(self.manifest[k])) for k in ("camera", "extrinsics")
        }:
            old[0].rename(self.tmp)  # a killed run's frames: continue after them
            self.manifest["frames"] = old[1]["frames"]
        remove_stale(self.root.parent, self.root.name)
        if self.tmp.exists() and not self.manifest["frames"]:
            shutil.rmtree(self.tmp)
        for sub in ("images", "lidar", "gt"):
            (self.tmp / sub).mkdir(parents=True, exist_ok=True)

    @staticmethod
    def resumable(root: str | Path) -> tuple[Path, dict] | None:
        """The hidden folder and progress manifest a killed writer of ``root`` left, if any."""
        root = Path(root)
        for p in sorted(root.parent.glob(f".{root.name}.partial-*")):
            m = STALE.match(p.name)
            if m is None or int(m["pid"]) == os.getpid() or _alive(int(m["pid"])):
                continue
            try:
                progress = json.loads((p / PROGRESS).read_text())
            except (OSError, ValueError):
                continue
            if isinstance(progress, dict) and isinstance(progress.get("frames"), list):
                return p, progress
        return None

    def add(
        self,
        rgb: np.ndarray,
        lidar: dict[str, np.ndarray],
        pose: np.ndarray,
        gt: dict | None = None,
        camera: CameraModel | None = None,
        extrinsics: Extrinsics | None = None,
        **info,
    ) -> int:
        """Append a frame; ``camera`` / ``extrinsics`` override the sequence's for this frame."""
        import cv2

        i = len(self.manifest["frames"])
        name = f"{i:06d}"
        ok, png = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
        if not ok:
            raise ValueError(f"image {name} does not encode as PNG (shape {rgb.shape}, {rgb.dtype})")
        (self.tmp / "images" / f"{name}.png").write_bytes(png.tobytes())  # an OSError names the file
        save_npz(self.tmp / "lidar" / f"{name}.npz", lidar)
        entry = {
            "index": i,
            "image": f"images/{name}.png",
            "lidar": f"lidar/{name}.npz",
            "pose": np.asarray(pose).tolist(),
            **info,
        }
        if camera is not None:
            entry["camera"] = camera_to_dict(camera)
        if extrinsics is not None:
            entry["extrinsics"] = {"matrix": extrinsics.matrix.tolist()}
        if gt:
            save_npz(self.tmp / "gt" / f"{name}.npz", gt)
            entry["gt"] = f"gt/{name}.npz"
        self.manifest["frames"].append(entry)
        tmp = self.tmp / f".{PROGRESS}.partial"
        tmp.write_text(json.dumps(self.manifest))
        tmp.replace(self.tmp / PROGRESS)  # what a resumed run continues from
        return i

    def close(self) -> Path:
        """Write the manifest and move the sequence into place (replacing an old one whole)."""
        (self.tmp / PROGRESS).unlink(missing_ok=True)
        (self.tmp / "manifest.json").write_text(json.dumps(self.manifest, indent=1))
        old = None
        if self.root.exists():
            old = self.root.parent / f".{self.root.name}.old-{os.getpid()}"
            self.root.rename(old)
        self.tmp.rename(self.root)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return self.root / "manifest.json"

    def abort(self) -> None:
        """Drop the frames written so far (the target is left as it was)."""
        shutil.rmtree(self.tmp, ignore_errors=True)
