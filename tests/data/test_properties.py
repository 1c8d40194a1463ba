"""Property-based tests (hypothesis, 1000 cases each): every reader, the sequence format and the
projection either return a well-formed result or raise one ValueError / FileNotFoundError that names
the file, whatever the input; never a TypeError / KeyError / IndexError from inside numpy or torch."""

from __future__ import annotations

import copy
import json
import math

import cv2
import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fusionnet.data.readers.cloud import camera_from_calib
from fusionnet.data.readers.kitti import kitti_camera_and_extrinsics, read_kitti_calib, read_velodyne_bin
from fusionnet.data.readers.nuscenes import read_nuscenes_sample
from fusionnet.data.readers.pcd import read_pcd, write_pcd
from fusionnet.data.sequence import Sequence, SequenceWriter
from fusionnet.geometry.equirectangular import EquirectangularCamera
from fusionnet.geometry.extrinsics import Extrinsics
from fusionnet.geometry.pinhole import PinholeCamera
from fusionnet.geometry.projection import project_points

CASES = settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
READ_ERRORS = (ValueError, FileNotFoundError)

leaf = st.none() | st.booleans() | st.integers(-(2**40), 2**40) | st.floats() | st.text(max_size=4)
json_value = st.recursive(
    leaf, lambda c: st.lists(c, max_size=5) | st.dictionaries(st.text(max_size=4), c, max_size=3), max_leaves=12
)


def _paths(obj, prefix=()):
    """Every (path) to a node of a JSON tree."""
    yield prefix
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list) else ()
    for k, v in items:
        yield from _paths(v, (*prefix, k))


@st.composite
def mutated(draw, doc):
    """``doc`` with one node replaced by an arbitrary JSON value or deleted."""
    doc = copy.deepcopy(doc)
    path = draw(st.sampled_from(list(_paths(doc))[1:]))
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    if isinstance(parent, dict) and draw(st.booleans()):
        del parent[path[-1]]
    else:
        parent[path[-1]] = draw(json_value)
    return doc


def _check_error(err: Exception, *names: str) -> None:
    assert isinstance(err, READ_ERRORS), f"{type(err).__name__}: {err}"
    assert any(n in str(err) for n in names), f"the error names no file: {err}"


# -- the sequence format -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sequence_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("seq") / "s"
    cam = PinholeCamera([[20.0, 0, 8], [0, 20, 6], [0, 0, 1]], 16, 12)
    w = SequenceWriter(root, cam, Extrinsics(torch.eye(4, dtype=torch.float64)), {"rig": {"h_l": 1.0}})
    rng = np.random.default_rng(0)
    for _ in range(2):
        xyz = np.c_[rng.uniform(-1, 1, (30, 2)), rng.uniform(2, 9, 30)].astype(np.float32)
        lidar = {"xyz": xyz, "ring": (np.arange(30) % 4).astype(np.int16), "intensity": np.ones(30, np.float32)}
        gt = {"range": np.ones((12, 16), np.float32), "free": np.zeros((12, 16), bool)}
        w.add(np.zeros((12, 16, 3), np.uint8), lidar, np.eye(4), gt=gt)
    w.close()
    return root


@CASES
@given(data=st.data())
def test_any_manifest_loads_or_names_the_file(sequence_root, data):
    good = json.loads((sequence_root / "manifest.json").read_text())
    bad = data.draw(mutated(good))
    text = json.dumps(bad)
    path = sequence_root / "manifest.json"
    try:
        path.write_text(text)
        seq = Sequence(sequence_root)
        for i in range(len(seq)):
            f = seq.load(i)
            assert f.points.ndim == 2 and f.points.shape[1] == 3
            assert f.rgb.shape[:2] == (f.camera.height, f.camera.width)
    except Exception as e:  # noqa: BLE001 - the property is about what is raised
        _check_error(e, str(sequence_root))
    finally:
        path.write_text(json.dumps(good))


@CASES
@given(cut=st.floats(0, 1), flips=st.lists(st.tuples(st.floats(0, 1), st.integers(0, 255)), max_size=4))
def test_damaged_npz_is_a_clear_error(sequence_root, cut, flips):
    good = json.loads((sequence_root / "manifest.json").read_text())
    path = sequence_root / good["frames"][0]["lidar"]
    blob = path.read_bytes()
    bad = bytearray(blob[: int(cut * len(blob))] if cut < 0.98 else blob)
    for pos, byte in flips:
        if bad:
            bad[int(pos * (len(bad) - 1))] = byte
    try:
        path.write_bytes(bytes(bad))
        f = Sequence(sequence_root).load(0)
        assert f.points.shape[1] == 3
    except Exception as e:  # noqa: BLE001
        _check_error(e, path.name)
    finally:
        path.write_bytes(blob)


# -- PCD --------------------------------------------------------------------------------------------

header_token = st.sampled_from(["0", "1", "-1", "3", "4", "8", "99999999999", "F", "U", "I", "x", "_", "ascii", ""])


@CASES
@given(kind=st.sampled_from(["ascii", "binary"]), line=st.integers(0, 10), tokens=st.lists(header_token, max_size=4),
       cut=st.floats(0, 1))  # fmt: skip
def test_any_pcd_header_or_truncation_reads_or_names_the_file(tmp_path_factory, kind, line, tokens, cut):
    path = tmp_path_factory.getbasetemp() / f"p_{kind}.pcd"
    write_pcd(path, {"x": np.arange(6, dtype=np.float32), "ring": np.arange(6, dtype=np.uint16)}, kind)
    head, _, body = path.read_bytes().partition(b"DATA " + kind.encode() + b"\n")
    lines = head.split(b"\n")
    i = 1 + line % (len(lines) - 2)
    lines[i] = lines[i].split(b" ")[0] + b" " + " ".join(tokens).encode()
    path.write_bytes(b"\n".join(lines) + b"DATA " + kind.encode() + b"\n" + body[: int(cut * len(body) * 1.2)])
    try:
        cloud = read_pcd(path)
        assert all(len(v) == cloud.width * cloud.height for v in cloud.values())
    except Exception as e:  # noqa: BLE001
        _check_error(e, path.name)


# -- KITTI ------------------------------------------------------------------------------------------

number = (st.floats(-1e3, 1e3) | st.sampled_from([math.nan, math.inf])).map(lambda v: f"{v:g}")
number = number | st.sampled_from(["a", ""])
calib_line = st.tuples(st.sampled_from(["P2", "R0_rect", "Tr_velo_to_cam", "R", "T", "calib_time", "X"]),
                       st.lists(number, max_size=13))  # fmt: skip


@CASES
@given(lines=st.lists(calib_line, max_size=6), nbytes=st.integers(0, 200))
def test_any_kitti_calib_or_scan_reads_or_names_the_file(tmp_path_factory, lines, nbytes):
    d = tmp_path_factory.getbasetemp()
    calib = d / "000000.txt"
    calib.write_text("\n".join(f"{k}: {' '.join(v)}" for k, v in lines))
    try:
        cam, ext = kitti_camera_and_extrinsics(read_kitti_calib(calib), 100, 50, 2, str(calib))
        assert torch.isfinite(cam.K).all() and torch.isfinite(ext.matrix).all()
    except Exception as e:  # noqa: BLE001
        _check_error(e, calib.name)
    scan = d / "000000.bin"
    scan.write_bytes(np.random.default_rng(nbytes).bytes(nbytes))
    try:
        pts, refl = read_velodyne_bin(scan)
        assert pts.shape == (nbytes // 16, 3) and refl.shape == (nbytes // 16,)
    except Exception as e:  # noqa: BLE001
        _check_error(e, scan.name)


# -- nuScenes and calib.json -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def nuscenes_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("nusc")
    data = root / "demo" / "data" / "nuscenes"
    data.mkdir(parents=True)
    (root / "derived").mkdir()
    pts = np.c_[np.random.default_rng(1).uniform(-5, 5, (40, 3)), np.ones(40), np.arange(40) % 32]
    pts.astype("<f4").tofile(data / "l.pcd.bin")
    cv2.imwrite(str(data / "c.jpg"), np.zeros((9, 16, 3), np.uint8))
    K = [[10.0, 0, 8], [0, 10, 4.5], [0, 0, 1]]
    cam = {"img_path": "c.jpg", "cam2img": K, "lidar2cam": np.eye(4).tolist()}
    info = {"lidar_points": {"lidar_path": "l.pcd.bin"}, "images": {"CAM_FRONT": cam}}
    (root / "derived" / "calib_and_boxes.json").write_text(json.dumps(info))
    return root, info


@CASES
@given(data=st.data())
def test_any_nuscenes_json_reads_or_names_the_file(nuscenes_root, data):
    root, good = nuscenes_root
    path = root / "derived" / "calib_and_boxes.json"
    try:
        path.write_text(json.dumps(data.draw(mutated(good))))
        f = read_nuscenes_sample(root)
        assert f.points.shape == (40, 3)
    except Exception as e:  # noqa: BLE001
        _check_error(e, str(root))
    finally:
        path.write_text(json.dumps(good))


CALIB = {
    "K": [[100.0, 0, 50], [0, 100, 25], [0, 0, 1]],
    "width": 100,
    "height": 50,
    "lidar_to_camera": [[0.0, -1, 0, 0], [0, 0, -1, 0], [1, 0, 0, 0], [0, 0, 0, 1]],
    "dist": [0.1, 0, 0, 0],
}


@CASES
@given(bad=mutated(CALIB))
def test_any_calib_json_gives_a_camera_or_names_the_file(bad):
    try:
        cam, ext = camera_from_calib(bad, "my/calib.json")
        assert cam.width > 0 and torch.isfinite(ext.matrix).all()
    except Exception as e:  # noqa: BLE001
        _check_error(e, "my/calib.json")


# -- projection ------------------------------------------------------------------------------------

coord = st.floats(-200, 200) | st.sampled_from([math.nan, math.inf, -math.inf, 0.0])


@CASES
@given(pts=st.lists(st.tuples(coord, coord, coord), min_size=0, max_size=40),
       q=st.tuples(*[st.floats(-1, 1)] * 4), t=st.tuples(*[st.floats(-5, 5)] * 3), pinhole=st.booleans())  # fmt: skip
def test_projection_properties(pts, q, t, pinhole):
    qn = torch.tensor(q, dtype=torch.float64)
    if qn.norm() < 1e-3:
        qn = torch.tensor([1.0, 0, 0, 0], dtype=torch.float64)
    w, x, y, z = (qn / qn.norm()).tolist()
    R = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    M = torch.eye(4, dtype=torch.float64)
    M[:3, :3], M[:3, 3] = torch.tensor(R, dtype=torch.float64), torch.tensor(t, dtype=torch.float64)
    ext = Extrinsics(M)
    K = [[300.0, 0, 160], [0, 300, 120], [0, 0, 1]]
    cam = PinholeCamera(K, 320, 240) if pinhole else EquirectangularCamera(360, 120)
    p = torch.tensor(pts, dtype=torch.float64).reshape(-1, 3)
    proj = project_points(p, cam, ext)
    v = proj.valid
    assert v.shape == (len(p),)
    assert not v[~torch.isfinite(p).all(1)].any()  # NaN / inf returns are never valid
    assert torch.isfinite(proj.depth[v]).all() and (proj.depth[v] > 0).all()
    assert ((proj.row[v] >= 0) & (proj.row[v] < cam.height) & (proj.col[v] >= 0) & (proj.col[v] < cam.width)).all()
    pc = ext.apply(p[v])
    if pinhole:
        assert (pc[:, 2] > 0).all()  # points behind the camera never project
    back = cam.unproject(proj.uv[v], proj.depth[v])
    torch.testing.assert_close(back, pc, atol=1e-6 * (1 + pc.abs().max().item() if len(pc) else 1), rtol=1e-6)


# -- ROS messages ----------------------------------------------------------------------------------


@CASES
@given(fields=st.lists(st.tuples(st.sampled_from(["x", "y", "z", "ring", "intensity"]), st.integers(-2, 40),
                                 st.integers(0, 9)), max_size=6),
       step=st.integers(-1, 32), w=st.integers(-1, 6), h=st.integers(-1, 3), nbytes=st.integers(0, 600),
       enc=st.sampled_from(["rgb8", "bgr8", "mono8", "yuv"]))  # fmt: skip
def test_any_ros_message_converts_or_is_refused(fields, step, w, h, nbytes, enc):
    from types import SimpleNamespace as NS

    from fusionnet.data.readers.rosbag import cloud_to_arrays, image_to_rgb

    data = np.random.default_rng(nbytes).integers(0, 256, nbytes, dtype=np.uint8)
    pf = [NS(name=n, offset=o, datatype=t) for n, o, t in fields]
    try:
        out = cloud_to_arrays(NS(is_bigendian=False, fields=pf, point_step=step, width=w, height=h, data=data))
        assert all(v.shape == (w * h,) for v in out.values())
    except ValueError as e:
        assert "PointCloud2" in str(e)
    try:
        img = image_to_rgb(NS(encoding=enc, width=w, height=h, step=step, data=data))
        assert img.shape == (h, w, 3) and img.dtype == np.uint8
    except ValueError as e:
        assert "image" in str(e)


# -- DGP ----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def dgp_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("dgp")
    (root / "calibration").mkdir()
    np.savez_compressed(root / "c.npz", data=np.random.default_rng(2).uniform(1, 5, (30, 4)))
    cv2.imwrite(str(root / "i.png"), np.zeros((9, 16, 3), np.uint8))
    intr = {"fx": 10.0, "fy": 10.0, "cx": 8.0, "cy": 4.5}
    pose = {"translation": {"x": 0.1, "y": 0, "z": 1}, "rotation": {"qw": 1.0, "qx": 0, "qy": 0, "qz": 0}}
    calib = {"names": ["CAM", "LIDAR"], "intrinsics": [intr, {}], "extrinsics": [pose, pose]}
    cloud = {"point_cloud": {"filename": "c.npz", "point_format": ["X", "Y", "Z", "INTENSITY"]}}
    data = [
        {"id": {"name": "LIDAR"}, "key": "a", "datum": cloud},
        {"id": {"name": "CAM"}, "key": "b", "datum": {"image": {"filename": "i.png"}}},
    ]
    scene = {"samples": [{"datum_keys": ["a", "b"], "calibration_key": "cc"}], "data": data}
    return root, scene, calib


@CASES
@given(data=st.data(), which=st.booleans())
def test_any_dgp_scene_or_calibration_reads_or_names_the_file(dgp_root, data, which):
    from fusionnet.data.readers.dgp import read_dgp_scene

    root, scene, calib = dgp_root
    s, c = (data.draw(mutated(scene)), calib) if which else (scene, data.draw(mutated(calib)))
    (root / "scene_x.json").write_text(json.dumps(s))
    (root / "calibration" / "cc.json").write_text(json.dumps(c))
    try:
        for _, load in read_dgp_scene(root):
            f = load()
            assert f.points.shape == (30, 3)
    except Exception as e:  # noqa: BLE001
        _check_error(e, str(root))


def test_the_unmutated_inputs_load(sequence_root, nuscenes_root, dgp_root):
    """The properties above are not vacuous: every fixture loads before it is damaged."""
    from fusionnet.data.readers.dgp import read_dgp_scene

    seq = Sequence(sequence_root)
    assert len(seq) == 2 and seq.load(1).points.shape == (30, 3)
    assert read_nuscenes_sample(nuscenes_root[0]).points.shape == (40, 3)
    cam, _ = camera_from_calib(CALIB, "calib.json")
    assert (cam.width, cam.height) == (100, 50)
    root, scene, calib = dgp_root
    (root / "scene_x.json").write_text(json.dumps(scene))
    (root / "calibration" / "cc.json").write_text(json.dumps(calib))
    f = read_dgp_scene(root)[0][1]()
    assert f.points.shape == (30, 3) and f.intensity.shape == (30,)
