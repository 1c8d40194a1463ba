"""TRI's DGP scenes (``scene_<hash>.json`` + ``point_cloud/<lidar>/*.npz`` + ``rgb/<camera>/*`` +
``calibration/<hash>.json``), read without the ``dgp`` package.

A scene lists samples; each sample names its datums (by key) and a calibration. A point-cloud
datum's ``.npz`` holds ``data`` (N, C) whose columns are the datum's ``point_format`` (X, Y, Z,
INTENSITY, RING, ...), in the LiDAR's own frame. The calibration gives, per sensor name, the
intrinsics (``fx fy cx cy skew``, optional ``k1 k2 p1 p2 k3``) and the extrinsics: the sensor's pose
(``translation {x y z}``, ``rotation {qx qy qz qw}``) in a common frame, so LiDAR -> camera is
``inv(T_camera) @ T_lidar``. The camera frame is the optical one (x right, y down, z forward).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from fusionnet.data.budget import cloud_bytes, load_npz, npz_headers
from fusionnet.data.frame import Frame, read_image_rgb
from fusionnet.data.readers.cloud import cloud_from_fields, json_matrix, malformed, quaternion_matrix, read_json
from fusionnet.geometry.extrinsics import Extrinsics
from fusionnet.geometry.pinhole import PinholeCamera


def pose_matrix(pose: dict, where: str) -> np.ndarray:
    """A DGP ``Pose`` (missing fields are proto3 defaults: 0, and an identity rotation) as 4x4."""
    if not isinstance(pose, dict):
        raise ValueError(f"{where}: a pose must be an object with translation and rotation")
    t, r = pose.get("translation", {}), pose.get("rotation", {"qw": 1.0})
    with malformed(where):
        m = np.eye(4)
        m[:3, :3] = quaternion_matrix(*(float(r.get(k, 0.0)) for k in ("qw", "qx", "qy", "qz")))
        m[:3, 3] = [float(t.get(k, 0.0)) for k in ("x", "y", "z")]
    return json_matrix(m.tolist(), (4, 4), where)


def _relative_file(root: Path, value, where: str) -> Path:
    """``root / value`` for a relative file name given as a JSON string; anything else is refused."""
    if not isinstance(value, str) or not value or len(value) > 1024 or "\0" in value:
        raise ValueError(f"{where}: expected a file name, got {value!r:.80}")
    return root / value


def _scene_file(src: Path) -> Path:
    if src.is_file():
        return src
    found = sorted(src.glob("scene_*.json")) or sorted(src.glob("scene*.json"))
    if not found:
        raise FileNotFoundError(f"no scene_<hash>.json in {src} (a DGP scene folder?)")
    return found[0]


def _datums(scene: dict, where: str) -> tuple[list[dict], dict[str, dict]]:
    with malformed(where):
        samples = scene["samples"]
        data = {d["key"]: d for d in scene["data"]}
        if not isinstance(samples, list):
            raise TypeError("'samples' is not a list")
        return samples, data


def _kind(datum: dict) -> str:
    value = datum.get("datum", {})
    return "point_cloud" if "point_cloud" in value else "image" if "image" in value else "other"


def read_dgp_scene(src: str | Path, camera: str | None = None, lidar: str | None = None):
    """``(name, loader)`` pairs, one per sample of a DGP scene (folder or ``scene_*.json``);
    ``camera`` / ``lidar``: sensor names (default: the first of each kind in the first sample)."""
    path = _scene_file(Path(src))
    samples, data = _datums(read_json(path), str(path))
    if not samples:
        raise ValueError(f"{path}: the scene has no samples")
    out = []
    for i, sample in enumerate(samples):

        def load(sample=sample, i=i):
            return _read_sample(path, sample, data, camera, lidar, i)

        out.append((f"sample{i:05d}", load))
    return out


def _pick(datums: list[dict], kind: str, name: str | None, where: str) -> dict:
    of_kind = [d for d in datums if _kind(d) == kind]
    names = [str(d.get("id", {}).get("name")) for d in of_kind]
    if not of_kind or (name is not None and name not in names):
        want = f"{kind} datum" + (f" named {name!r}" if name else "")
        raise ValueError(f"{where}: no {want} (have {names})")
    return of_kind[names.index(name) if name is not None else 0]


def _read_sample(path: Path, sample: dict, data: dict, camera, lidar, i: int) -> Frame:
    root, where = path.parent, f"{path}: samples[{i}]"
    with malformed(where):
        datums = [data[k] for k in sample["datum_keys"]]
        calib_key = sample["calibration_key"]
    with malformed(where):
        cam_d, lid_d = _pick(datums, "image", camera, where), _pick(datums, "point_cloud", lidar, where)
    cpath = _relative_file(root / "calibration", f"{calib_key}.json" if isinstance(calib_key, str) else None, where)
    calib = read_json(cpath)
    with malformed(str(cpath)):
        names = list(calib["names"])
        cam_name, lid_name = cam_d["id"]["name"], lid_d["id"]["name"]
        for n in (cam_name, lid_name):
            if n not in names:
                raise KeyError(f"no calibration for sensor {n!r} (have {names})")
        intr = calib["intrinsics"][names.index(cam_name)]
        T_cam = pose_matrix(calib["extrinsics"][names.index(cam_name)], f"{cpath}: extrinsics of {cam_name}")
        T_lid = pose_matrix(calib["extrinsics"][names.index(lid_name)], f"{cpath}: extrinsics of {lid_name}")
        K = [
            [float(intr["fx"]), float(intr.get("skew", 0.0)), float(intr["cx"])],
            [0, float(intr["fy"]), float(intr["cy"])],
        ]
        dist = [float(intr.get(k, 0.0)) for k in ("k1", "k2", "p1", "p2", "k3")]
    with malformed(f"{where}: image datum"):
        image_path = _relative_file(root, cam_d["datum"]["image"]["filename"], f"{where}: image datum")
    image = read_image_rgb(image_path)
    pts, inten, ring = _read_cloud(root, lid_d["datum"]["point_cloud"], where)
    with malformed(f"{cpath}: {cam_name}"):
        pinhole = PinholeCamera(K + [[0, 0, 1.0]], image.shape[1], image.shape[0], dist)
        ext = Extrinsics(torch.from_numpy(np.linalg.inv(T_cam) @ T_lid))
    return Frame(pts, image, pinhole, ext, intensity=inten, ring=ring, name=f"dgp_{i:05d}")


def _read_cloud(root: Path, pc: dict, where: str):
    with malformed(f"{where}: point_cloud"):
        fmt = [str(c) for c in pc.get("point_format") or ["X", "Y", "Z"]]
        fpath = _relative_file(root, pc["filename"], f"{where}: point_cloud")
    if not fpath.is_file():
        raise FileNotFoundError(f"DGP point cloud not found: {fpath}")
    z = load_npz(fpath, cloud_bytes(), ("data",))
    if "data" not in z:
        raise ValueError(f"{fpath}: not a DGP point-cloud npz with 'data' (arrays: {sorted(npz_headers(fpath))})")
    arr = z["data"]
    if arr.dtype.names is None and (arr.ndim != 2 or arr.shape[1] != len(fmt) or arr.dtype.kind not in "fiu"):
        raise ValueError(f"{fpath}: 'data' is {arr.shape} {arr.dtype}, point_format has {len(fmt)} columns {fmt}")
    cols = fmt if arr.dtype.names is None else list(arr.dtype.names)
    fields = {c.lower(): (arr[:, k] if arr.dtype.names is None else arr[c]) for k, c in enumerate(cols)}
    pts, ring, inten = cloud_from_fields(fields, f"{fpath} (point_format {fmt})")
    return pts, inten, ring
