"""``fusionnet-calib`` on files written the way calibration tools write them: a nested JSON of a
calibration toolbox (OpenCalib style), ``K:`` / ``D:`` / ``T:`` text, KITTI object text (one file
for both) and KITTI raw (``calib_cam_to_cam.txt`` + ``calib_velo_to_cam.txt``). Each calib.json must
project points as ``cv2.projectPoints`` does with the tool's own numbers (1e-6 px), and the KITTI
ones as the KITTI reader does."""

import json

import cv2
import numpy as np
import pytest
import torch

from fusionnet.cli.calib import main as calib_main
from fusionnet.config import shared_data_dir
from fusionnet.data.readers.calib_files import read_extrinsics, read_intrinsics
from fusionnet.data.readers.cloud import camera_from_calib
from fusionnet.data.readers.kitti import read_kitti_calib, read_kitti_object_frame

K = np.array([[721.5, 0.0, 609.6], [0.0, 721.5, 172.9], [0.0, 0.0, 1.0]])
DIST = [-0.12, 0.03, 0.001, -0.0005, 0.0]
ROT, _ = cv2.Rodrigues(np.array([1.2, -1.1, 1.3]))
T_LC = np.eye(4)
T_LC[:3, :3], T_LC[:3, 3] = ROT, [0.05, -0.3, -0.2]
PTS = np.random.default_rng(0).uniform([-8, -8, -2], [8, 8, 2], (400, 3))


def _project(calib_path):
    cam, ext = camera_from_calib(json.loads(calib_path.read_text()))
    pc = ext.apply(torch.from_numpy(PTS))
    uv, depth, valid = cam.project(pc)
    return uv.numpy(), valid.numpy() & (depth.numpy() > 0.5)


def _reference(T, K_, dist):
    rvec, _ = cv2.Rodrigues(T[:3, :3])
    uv, _ = cv2.projectPoints(PTS, rvec, T[:3, 3], K_, np.asarray(dist, float))
    return uv[:, 0]


def _run(tmp_path, intr, extr, *extra):
    out = tmp_path / "calib.json"
    assert calib_main(["--intrinsics", str(intr), "--extrinsics", str(extr), *extra, f"out={out}"]) == 0
    return out


def _assert_projects_like(out, T, K_, dist):
    uv, ok = _project(out)
    ref = _reference(T, K_, dist)
    front = (PTS @ T[:3, :3].T + T[:3, 3])[:, 2] > 0.5
    sel = ok & front & (np.abs(ref).max(1) < 5000)
    assert sel.sum() > 20
    assert np.abs(uv[sel] - ref[sel]).max() < 1e-6


def test_nested_toolbox_json(tmp_path):
    intr = {"center_camera-intrinsic": {"sensor_name": "center_camera", "param": {
        "img_dist_w": 1242, "img_dist_h": 375,
        "cam_K": {"rows": 3, "cols": 3, "type": "FLOAT", "data": K.tolist()},
        "cam_dist": {"rows": 1, "cols": 5, "type": "FLOAT", "data": [DIST]}}}}  # fmt: skip
    extr = {"top_center_lidar-to-center_camera-extrinsic": {"param": {
        "time_lag": 0, "sensor_calib": {"rows": 4, "cols": 4, "type": "FLOAT", "data": T_LC.tolist()}}}}  # fmt: skip
    (tmp_path / "intrinsic.json").write_text(json.dumps(intr, indent=2))
    (tmp_path / "extrinsic.json").write_text(json.dumps(extr, indent=2))
    out = _run(tmp_path, tmp_path / "intrinsic.json", tmp_path / "extrinsic.json")
    _assert_projects_like(out, T_LC, K, DIST)


def test_ambiguous_nested_json_is_one_clear_error(tmp_path, capsys):
    two = {"cam_a": {"cam_K": {"data": K.tolist()}}, "cam_b": {"cam_K": {"data": (K * 2).tolist()}}, "width": 10,
           "height": 10}  # fmt: skip
    (tmp_path / "two.json").write_text(json.dumps(two))
    with pytest.raises(ValueError, match=r"the camera matrix is ambiguous: 2 entries \(cam_a.cam_K, cam_b.cam_K\)"):
        read_intrinsics(tmp_path / "two.json")


def test_k_d_t_text(tmp_path):
    k_line = "K: " + " ".join(repr(float(v)) for v in K.ravel())
    (tmp_path / "intrinsics.txt").write_text(f"{k_line}\nD: {' '.join(map(str, DIST))}\nwidth: 1242\nheight: 375\n")
    (tmp_path / "extrinsics.txt").write_text("T: " + " ".join(repr(float(v)) for v in T_LC.ravel()) + "\n")
    out = _run(tmp_path, tmp_path / "intrinsics.txt", tmp_path / "extrinsics.txt")
    _assert_projects_like(out, T_LC, K, DIST)


def _kitti_reference():
    src = shared_data_dir() / "kitti_object_3frames/data/object/training"
    if not src.is_dir():
        pytest.skip("shared KITTI frames not available")
    f = read_kitti_object_frame(src, "000000")
    return src / "calib" / "000000.txt", f


def _assert_like_reader(out, f):
    cam, ext = camera_from_calib(json.loads(out.read_text()))
    pts = torch.from_numpy(PTS)
    a, _, va = cam.project(ext.apply(pts))
    b, _, vb = f.camera.project(f.extrinsics.apply(pts))
    ok = (va & vb).numpy()
    assert ok.sum() > 20 and np.abs((a - b).numpy()[ok]).max() < 1e-6


def test_kitti_object_text_as_both_files(tmp_path):
    calib, f = _kitti_reference()
    out = _run(tmp_path, calib, calib, "--width", str(f.camera.width), "--height", str(f.camera.height))
    _assert_like_reader(out, f)


def test_kitti_raw_pair(tmp_path):
    calib, f = _kitti_reference()
    kc = read_kitti_calib(calib)
    fmt = lambda v: " ".join(f"{x:.12e}" for x in v.ravel())  # noqa: E731
    (tmp_path / "calib_cam_to_cam.txt").write_text(
        "calib_time: 09-Jan-2012 13:57:47\ncorner_dist: 9.950000e-02\n"
        f"S_rect_02: {f.camera.width:.6e} {f.camera.height:.6e}\nR_rect_00: {fmt(kc['R0_rect'])}\n"
        f"P_rect_02: {fmt(kc['P2'])}\n"
    )
    Tr = kc["Tr_velo_to_cam"].reshape(3, 4)
    (tmp_path / "calib_velo_to_cam.txt").write_text(
        f"calib_time: 15-Mar-2012 11:37:16\nR: {fmt(Tr[:, :3])}\nT: {fmt(Tr[:, 3])}\ndelta_f: 0 0\ndelta_c: 0 0\n"
    )
    out = _run(tmp_path, tmp_path / "calib_cam_to_cam.txt", tmp_path / "calib_velo_to_cam.txt")
    _assert_like_reader(out, f)
    bare = read_extrinsics(tmp_path / "calib_velo_to_cam.txt")  # without its companion: Tr alone
    assert np.allclose(bare[:3], Tr)


@pytest.mark.parametrize("form", ["bare 4x4", "bare 3x4", "P2: 4x4"])
def test_a_projection_of_twelve_or_sixteen_numbers_gives_the_camera_matrix(tmp_path, form):
    """A bare projection text (the 3 x 4 ``P2`` padded to 4 x 4 by some KITTI derivatives, or not)
    and a ``P2:`` line of 16 numbers give ``K`` = its left 3 x 3 block; projected as OpenCV does."""
    P = np.hstack([K, np.array([[44.9], [0.2], [0.003]])])
    nums = np.vstack([P, [0, 0, 0, 1]]) if "4x4" in form else P
    text = " ".join(f"{v:.10g}" for v in nums.ravel())
    intr = tmp_path / "p2.txt"
    intr.write_text(f"P2: {text}\n" if form.startswith("P2") else "\n".join(text.split(" ", 4)) + "\n")
    ext = tmp_path / "t.txt"
    ext.write_text(" ".join(f"{v:.17g}" for v in T_LC.ravel()))
    out = tmp_path / "calib.json"
    assert calib_main(["--intrinsics", str(intr), "--extrinsics", str(ext), "--width", "1242", "--height", "375",
                       f"out={out}"]) == 0  # fmt: skip
    got = json.loads(out.read_text())
    assert np.allclose(got["K"], K)
    uv, ok = _project(out)
    ref = _reference(np.asarray(got["lidar_to_camera"]), K, np.zeros(5))
    assert ok.any() and np.abs(uv[ok] - ref[ok]).max() < 1e-6


def test_a_sixteen_number_projection_needs_its_last_row(tmp_path):
    bad = tmp_path / "p.txt"
    bad.write_text(" ".join(["1"] * 16))
    with pytest.raises(ValueError, match="16 numbers but its last row is not 0 0 0 1"):
        read_intrinsics(bad, 100, 100)
    bad.write_text(" ".join(["1"] * 10))
    with pytest.raises(ValueError, match="expected 9 \\(K\\), 12 or 16 \\(a projection\\) numbers, found 10"):
        read_intrinsics(bad, 100, 100)
