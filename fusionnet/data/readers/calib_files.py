"""Calibration files from common tools -> the generic ``calib.json`` of the importers.

``calib.json`` (every importer that has no calibration of its own: ``pcd``, ``rosbag``)::

    {"K": [[fx, s, cx], [0, fy, cy], [0, 0, 1]], "width": W, "height": H,
     "lidar_to_camera": 4x4 (a LiDAR-frame point -> the camera's optical frame: x right, y down,
                         z forward), "dist": [k1, k2, p1, p2, k3] (optional, OpenCV's model)}

Intrinsics read from: a ROS ``camera_info`` YAML (``image_width``, ``camera_matrix.data``,
``distortion_coefficients.data``), an OpenCV ``FileStorage`` YAML / XML (``camera_matrix``,
``distortion_coefficients``, ``image_width``, ``image_height``), a JSON / YAML with ``K`` /
``cam_K`` or ``fx fy cx cy`` at any depth (calibration toolboxes nest them under the sensor's name
and ``param``; two different entries are an error naming both), a ``K:`` [``D:``] [``width:``
``height:``] text, or a KITTI calibration text (``P2`` / ``P_rect_02``; size from ``S_rect_02`` or
given separately).

Extrinsics read from: a text file of 12 or 16 numbers (a 3x4 / 4x4 matrix, row-major), of 7 numbers
``x y z qx qy qz qw`` (ROS ``static_transform_publisher`` order), a ``T:`` text (12 or 16 numbers),
a KITTI text (``Tr_velo_to_cam`` or ``R`` + ``T``; with the intrinsics file's ``R_rect_00`` /
``R0_rect`` and the camera offset of ``P_rect_02`` / ``P2`` when it is KITTI text too, as the KITTI
readers chain them: the object calibration serves as both files, KITTI raw is
``calib_cam_to_cam.txt`` + ``calib_velo_to_cam.txt``), or a JSON / YAML with ``matrix`` /
``sensor_calib`` (4x4, at any depth) or ``translation`` + ``rotation`` (a quaternion ``{x y z w}`` /
``{qx qy qz qw}`` or a 3x3 matrix). Tools differ in direction: say whether the file maps LiDAR
points into the camera (``lidar_to_camera``, the default) or the camera's into the LiDAR frame
(``camera_to_lidar``, e.g. a tf from LiDAR to camera frame).
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import yaml

from fusionnet.data.partials import write_text_atomic
from fusionnet.data.readers.cloud import camera_from_calib, json_matrix, quaternion_matrix
from fusionnet.data.readers.kitti import read_kitti_calib


def _load_mapping(path: Path) -> dict | None:
    """A JSON / YAML / OpenCV FileStorage file as a dict (None when it is not one)."""
    text = path.read_text(errors="replace")
    if text.lstrip().startswith("%YAML") or path.suffix.lower() == ".xml":
        return _opencv_storage(path)
    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as e:
        raise ValueError(f"{path}: not valid {'JSON' if path.suffix == '.json' else 'YAML'} ({e})") from None
    return data if isinstance(data, dict) else None


def _opencv_storage(path: Path) -> dict:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        if not fs.isOpened():
            raise ValueError(f"{path}: OpenCV FileStorage cannot open it")
        out: dict = {}
        root = fs.root()
        for key in root.keys():
            node = fs.getNode(key)
            if node.isMap() and node.mat() is not None:
                out[key] = node.mat().tolist()
            elif node.isSeq():
                out[key] = [node.at(i).real() for i in range(node.size())]
            elif node.isReal() or node.isInt():
                out[key] = node.real()
        return out
    finally:
        fs.release()


def find_key(m, names: tuple[str, ...], path: Path, what: str):
    """``(key path, value)`` of the one entry named one of ``names`` anywhere in a nested mapping
    (calibration tools nest them: ``{"<sensor>": {"param": {"cam_K": {"data": ...}}}}``), or None.

    Raises:
        ValueError: several entries with different values (the message lists where they are).
    """
    found: list[tuple[str, object]] = []

    def walk(node, where):
        if isinstance(node, dict):
            for k, v in node.items():
                here = f"{where}.{k}" if where else str(k)
                if k in names and not (isinstance(v, dict) and "data" not in v):
                    found.append((here, v))
                else:
                    walk(v, here)
        elif isinstance(node, list) and len(node) < 64 and any(isinstance(x, dict) for x in node):
            for i, v in enumerate(node):
                walk(v, f"{where}[{i}]")

    walk(m, "")
    if not found:
        return None
    distinct = {json.dumps(v, sort_keys=True, default=str) for _, v in found}
    if len(distinct) > 1:
        raise ValueError(f"{path}: {what} is ambiguous: {len(found)} entries ({', '.join(w for w, _ in found)})")
    return found[0]


def _numbers(value, where: str) -> np.ndarray:
    if isinstance(value, dict) and "data" in value:  # ROS / OpenCV {rows, cols, data}
        value = value["data"]
    try:
        arr = np.asarray(value, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise ValueError(f"{where}: expected numbers, got {value!r:.80}") from None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{where}: non-finite values")
    return arr


def read_intrinsics(path: str | Path, width: int | None = None, height: int | None = None, cam: int = 2) -> dict:
    """``{"K", "width", "height", "dist"?}`` from an intrinsics file (see the module doc)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"intrinsics file not found: {path}")
    m = None if path.suffix.lower() == ".txt" else _load_mapping(path)
    if m is None and ":" not in path.read_text(errors="replace"):  # bare numbers: K (9) or P (12, 16)
        out = _intrinsics_from_numbers(path)
    elif m is None:  # KEY: values text (KITTI, or K / D / width / height)
        out = _intrinsics_from_text(read_kitti_calib(path), path, cam)
    else:
        out = _intrinsics_from_mapping(m, path)
    if width is not None:
        out["width"] = int(width)
    if height is not None:
        out["height"] = int(height)
    if "width" not in out or "height" not in out:
        raise ValueError(f"{path}: the file gives no image size; pass width and height")
    return out


def projection_3x4(P: np.ndarray | None, path, name: str) -> np.ndarray | None:
    """A camera projection of 12 numbers (3 x 4) or 16 (4 x 4 with a last row ``0 0 0 1``, as some
    KITTI derivatives write ``P2``) as 3 x 4; None when absent."""
    if P is None:
        return None
    if P.size == 16:
        if not np.allclose(P.reshape(4, 4)[3], [0, 0, 0, 1]):
            raise ValueError(f"{path}: {name} has 16 numbers but its last row is not 0 0 0 1")
        return P.reshape(4, 4)[:3]
    if P.size != 12:
        raise ValueError(f"{path}: {name} has {P.size} numbers, expected a 3x4 (or 4x4) projection")
    return P.reshape(3, 4)


def _intrinsics_from_numbers(path: Path) -> dict:
    try:
        v = np.array(path.read_text(errors="replace").replace(",", " ").split(), dtype=np.float64)
    except ValueError:
        raise ValueError(f"{path}: expected KEY: values lines or 9, 12 or 16 numbers") from None
    if v.size == 9:
        return {"K": v.reshape(3, 3).tolist()}
    if v.size in (12, 16):
        P = projection_3x4(v, path, "the projection")
        assert P is not None
        return {"K": P[:, :3].tolist()}
    raise ValueError(f"{path}: expected 9 (K), 12 or 16 (a projection) numbers, found {v.size}")


def _intrinsics_from_text(kc: dict, path: Path, cam: int) -> dict:
    """``K:`` (9) [``D:``] [``width:`` ``height:``] text, or KITTI's ``P<cam>`` / ``P_rect_0<cam>``: the
    left 3x3 block is the camera matrix (its 4th column, the offset from camera 0, goes into the
    extrinsics read from the same file: :func:`read_extrinsics`)."""
    if "K" in kc:
        if kc["K"].size != 9:
            raise ValueError(f"{path}: K has {kc['K'].size} numbers, expected a 3x3 matrix")
        out: dict = {"K": kc["K"].reshape(3, 3).tolist()}
        d = kc.get("D", np.zeros(0))
        if d.size and np.any(d):
            if d.size not in (4, 5):
                raise ValueError(f"{path}: D has {d.size} coefficients; only k1 k2 p1 p2 [k3] are supported")
            out["dist"] = d.tolist()
        for key in ("width", "height"):
            if key in kc and kc[key].size == 1:
                out[key] = int(kc[key][0])
        return out
    P = projection_3x4(kc.get(f"P{cam}", kc.get(f"P_rect_{cam:02d}")), path, f"P{cam}")
    if P is None:
        raise ValueError(f"{path}: no K (3x3) nor P{cam} / P_rect_{cam:02d} (3x4) in this calibration text")
    out = {"K": P[:, :3].tolist()}
    size = kc.get(f"S_rect_{cam:02d}")
    if size is not None and size.size == 2:
        out["width"], out["height"] = int(size[0]), int(size[1])
    return out


def _intrinsics_from_mapping(m: dict, path: Path) -> dict:
    out: dict = {}
    hit = find_key(m, ("camera_matrix", "K", "k", "intrinsic_matrix", "cameraMatrix", "cam_K", "intrinsic"), path,
                   "the camera matrix")  # fmt: skip
    if hit is not None:
        where, value = hit
        v = _numbers(value, f"{path}: {where}")
        if v.size != 9:
            raise ValueError(f"{path}: {where} has {v.size} numbers, expected a 3x3 matrix")
        out["K"] = v.reshape(3, 3).tolist()
    else:
        parts = {k: find_key(m, (k,), path, k) for k in ("fx", "fy", "cx", "cy", "skew")}
        if all(parts[k] is not None for k in ("fx", "fy", "cx", "cy")):
            fx, fy, cx, cy = (float(_numbers(parts[k][1], f"{path}: {k}")[0]) for k in ("fx", "fy", "cx", "cy"))
            skew = float(_numbers(parts["skew"][1], f"{path}: skew")[0]) if parts["skew"] else 0.0
            out["K"] = [[fx, skew, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]
    if out.get("K") is None:
        raise ValueError(f"{path}: no camera matrix (camera_matrix, K, cam_K, or fx fy cx cy) anywhere in the file")
    hit = find_key(m, ("distortion_coefficients", "dist", "D", "d", "distCoeffs", "dist_coeffs", "cam_dist",
                       "distortion"), path, "the distortion")  # fmt: skip
    if hit is not None and hit[1] is not None:
        where, value = hit
        d = _numbers(value, f"{path}: {where}")
        if d.size and np.any(d):
            if d.size not in (4, 5, 8) or (d.size == 8 and np.any(d[5:])):
                raise ValueError(f"{path}: {where} has {d.size} coefficients; only k1 k2 p1 p2 [k3] are supported")
            out["dist"] = d[:5].tolist()
    for key, names in (("width", ("image_width", "width", "img_dist_w", "img_w")),
                       ("height", ("image_height", "height", "img_dist_h", "img_h"))):  # fmt: skip
        hit = find_key(m, names, path, f"the image {key}")
        if hit is not None:
            out[key] = int(_numbers(hit[1], f"{path}: {hit[0]}")[0])
    return out


def read_extrinsics(
    path: str | Path, direction: str = "lidar_to_camera", companion: str | Path | None = None
) -> np.ndarray:
    """The 4x4 LiDAR -> camera transform from an extrinsics file (see the module doc).

    ``companion``: the intrinsics file, when it is KITTI text too: its ``R_rect_00`` / ``R0_rect`` and
    the camera's offset in ``P_rect_02`` / ``P2`` join the chain (KITTI raw keeps them in
    ``calib_cam_to_cam.txt``, apart from ``calib_velo_to_cam.txt``)."""
    if direction not in ("lidar_to_camera", "camera_to_lidar"):
        raise ValueError(f"direction must be lidar_to_camera or camera_to_lidar, got {direction!r}")
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"extrinsics file not found: {path}")
    extra: dict = {}
    if companion is not None and Path(companion).suffix.lower() == ".txt" and Path(companion) != path:
        try:
            extra = read_kitti_calib(companion)
        except ValueError:
            extra = {}
    T = _extrinsics_matrix(path, extra)
    return np.linalg.inv(T) if direction == "camera_to_lidar" else T


def _extrinsics_matrix(path: Path, extra: dict | None = None) -> np.ndarray:
    if path.suffix.lower() in (".json", ".yaml", ".yml", ".xml"):
        m = _load_mapping(path)
        if m is None:
            raise ValueError(f"{path}: expected an object with 'matrix' or 'translation' + 'rotation'")
        return _extrinsics_from_mapping(m, path)
    text = path.read_text(errors="replace")
    if ":" in text:  # KEY: values (KITTI, or T: 12 / 16 numbers)
        kc = {**(extra or {}), **read_kitti_calib(path)}
        if "T" in kc and kc["T"].size in (12, 16) and "Tr_velo_to_cam" not in kc:
            return np.vstack([kc["T"].reshape(-1, 4)[:3], [0, 0, 0, 1]])
        if "Tr_velo_to_cam" not in kc or kc["Tr_velo_to_cam"].size != 12:
            raise ValueError(f"{path}: no Tr_velo_to_cam (or R + T, or T: 3x4 / 4x4) in this calibration text")
        T = np.vstack([kc["Tr_velo_to_cam"].reshape(3, 4), [0, 0, 0, 1]])
        return _kitti_chain(kc, T, path)
    try:
        v = np.array(text.replace(",", " ").split(), dtype=np.float64)
    except ValueError:
        raise ValueError(f"{path}: expected 7, 12 or 16 numbers") from None
    if v.size == 7:
        return _rigid(v[:3], quaternion_matrix(v[6], v[3], v[4], v[5]))
    if v.size in (12, 16):
        return np.vstack([v.reshape(-1, 4)[:3], [0, 0, 0, 1]])
    raise ValueError(f"{path}: expected 7 (x y z qx qy qz qw), 12 or 16 numbers, found {v.size}")


def _kitti_chain(kc: dict, T: np.ndarray, path: Path, cam: int = 2) -> np.ndarray:
    """KITTI's full LiDAR -> camera-<cam> chain ``[I | K^-1 p4] R0_rect Tr_velo_to_cam`` when the file
    has them (the object-benchmark and raw ``calib_cam_to_cam`` forms), else ``Tr_velo_to_cam``."""
    R0 = kc.get("R0_rect", kc.get("R_rect_00"))
    P = projection_3x4(kc.get(f"P{cam}", kc.get(f"P_rect_{cam:02d}")), path, f"P{cam}")
    if R0 is not None and R0.size == 9:
        m = np.eye(4)
        m[:3, :3] = R0.reshape(3, 3)
        T = m @ T
    if P is not None:
        if abs(np.linalg.det(P[:, :3])) < 1e-12:
            raise ValueError(f"{path}: P{cam}'s left 3 x 3 block is singular")
        m = np.eye(4)
        m[:3, 3] = np.linalg.solve(P[:, :3], P[:, 3])
        T = m @ T
    return T


def _rigid(t, R) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _extrinsics_from_mapping(m: dict, path: Path) -> np.ndarray:
    hit = find_key(m, ("matrix", "lidar_to_camera", "T", "transform", "sensor_calib", "extrinsic", "Tr_velo_to_cam"),
                   path, "the extrinsic matrix")  # fmt: skip
    if hit is not None and not (isinstance(hit[1], dict) and "data" not in hit[1]):
        where, value = hit
        v = _numbers(value, f"{path}: {where}")
        if v.size not in (12, 16):
            raise ValueError(f"{path}: {where} has {v.size} numbers, expected 12 or 16")
        return np.vstack([v.reshape(-1, 4)[:3], [0, 0, 0, 1]])
    if "translation" not in m or "rotation" not in m:
        raise ValueError(f"{path}: expected 'matrix' (4x4) or 'translation' + 'rotation'")
    t, r = m["translation"], m["rotation"]
    t = [t[k] for k in ("x", "y", "z")] if isinstance(t, dict) else t
    t = _numbers(t, f"{path}: translation")
    if t.size != 3:
        raise ValueError(f"{path}: translation has {t.size} numbers, expected 3")
    if isinstance(r, dict):
        q = {k.lstrip("q"): r[k] for k in r}
        try:
            R = quaternion_matrix(*(float(q[k]) for k in ("w", "x", "y", "z")))
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"{path}: rotation must be a quaternion {{x, y, z, w}} ({e})") from None
    else:
        rv = _numbers(r, f"{path}: rotation")
        if rv.size == 4:  # x y z w, as ROS / scipy write it
            R = quaternion_matrix(rv[3], rv[0], rv[1], rv[2])
        elif rv.size == 9:
            R = rv.reshape(3, 3)
        else:
            raise ValueError(f"{path}: rotation has {rv.size} numbers: a quaternion (4) or a matrix (9)")
    return _rigid(t, R)


def write_calib_json(intrinsics: dict, lidar_to_camera: np.ndarray, out: str | Path) -> dict:
    """Check (through the importers' own loader) and write a ``calib.json``; returns the dict."""
    calib = {**intrinsics, "lidar_to_camera": json_matrix(lidar_to_camera.tolist(), (4, 4), "extrinsics").tolist()}
    camera_from_calib(calib, str(out))  # the camera and a rigid transform, or a ValueError naming out
    write_text_atomic(out, json.dumps(calib, indent=1))
    return calib
