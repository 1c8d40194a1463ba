"""Calibration files of common tools -> calib.json, written by the tools' own writers (OpenCV
FileStorage, PyYAML in ROS camera_info layout, scipy quaternions) and checked end to end: the
calib.json loads through the importers' loader and gives the camera and transform we started from."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from fusionnet.cli.calib import main as calib_main
from fusionnet.data.readers.calib_files import read_extrinsics, read_intrinsics, write_calib_json
from fusionnet.data.readers.cloud import camera_from_calib

K = np.array([[612.5, 0.0, 330.2], [0.0, 610.1, 241.7], [0.0, 0.0, 1.0]])
D = np.array([-0.21, 0.05, 0.001, -0.0005, 0.0])
T = np.eye(4)
T[:3, :3] = Rotation.from_euler("xyz", [-91.0, 1.5, -88.0], degrees=True).as_matrix()
T[:3, 3] = [0.05, -0.12, -0.08]


def _ros_camera_info(path):
    info = {"image_width": 640, "image_height": 480, "camera_name": "cam", "distortion_model": "plumb_bob",
            "camera_matrix": {"rows": 3, "cols": 3, "data": K.ravel().tolist()},
            "distortion_coefficients": {"rows": 1, "cols": 5, "data": D.tolist()},
            "projection_matrix": {"rows": 3, "cols": 4, "data": np.c_[K, np.zeros(3)].ravel().tolist()}}  # fmt: skip
    path.write_text(yaml.safe_dump(info))


def _opencv_storage(path):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write("camera_matrix", K)
    fs.write("distortion_coefficients", D.reshape(1, 5))
    fs.release()


@pytest.mark.parametrize("kind", ["ros.yaml", "opencv.yaml", "opencv.xml", "fx.json"])
def test_intrinsics_formats(tmp_path, kind):
    path = tmp_path / kind
    if kind == "ros.yaml":
        _ros_camera_info(path)
    elif kind.startswith("opencv"):
        _opencv_storage(path)
    else:
        path.write_text(json.dumps({"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2], "dist": D.tolist()}))
    intr = read_intrinsics(path, **({"width": 640, "height": 480} if kind == "fx.json" else {}))
    np.testing.assert_allclose(intr["K"], K, atol=1e-12)
    np.testing.assert_allclose(intr["dist"], D, atol=1e-12)
    assert (intr["width"], intr["height"]) == (640, 480)


@pytest.mark.parametrize("kind", ["4x4.txt", "3x4.txt", "xyzq.txt", "quat.yaml", "matrix.json", "kitti.txt"])
def test_extrinsics_formats(tmp_path, kind):
    path = tmp_path / kind
    qx, qy, qz, qw = Rotation.from_matrix(T[:3, :3]).as_quat().tolist()
    if kind == "4x4.txt":
        np.savetxt(path, T)
    elif kind == "3x4.txt":
        np.savetxt(path, T[:3].reshape(1, 12), delimiter=",")
    elif kind == "xyzq.txt":
        path.write_text(" ".join(repr(float(v)) for v in [*T[:3, 3], qx, qy, qz, qw]))
    elif kind == "quat.yaml":
        path.write_text(yaml.safe_dump({"translation": dict(zip("xyz", T[:3, 3].tolist(), strict=True)),
                                        "rotation": {"x": qx, "y": qy, "z": qz, "w": qw}}))  # fmt: skip
    elif kind == "matrix.json":
        path.write_text(json.dumps({"matrix": T.tolist()}))
    else:
        nums = [" ".join(repr(float(v)) for v in a) for a in (T[:3, :3].ravel(), T[:3, 3])]
        path.write_text(f"R: {nums[0]}\nT: {nums[1]}")
    np.testing.assert_allclose(read_extrinsics(path), T, atol=1e-12)
    np.testing.assert_allclose(read_extrinsics(path, "camera_to_lidar"), np.linalg.inv(T), atol=1e-12)


def test_cli_writes_a_calib_json_the_importers_load(tmp_path, capsys):
    _ros_camera_info(tmp_path / "camera_info.yaml")
    np.savetxt(tmp_path / "T_lidar_camera.txt", np.linalg.inv(T))  # the camera's pose in the LiDAR frame
    out = tmp_path / "calib.json"
    args = ["--intrinsics", str(tmp_path / "camera_info.yaml"), "--extrinsics", str(tmp_path / "T_lidar_camera.txt")]
    assert calib_main([*args, "--direction", "camera_to_lidar", f"out={out}"]) == 0
    printed = capsys.readouterr().out
    assert "640x480" in printed and str(np.round(np.linalg.inv(T)[:3, 3], 3).tolist()) in printed
    cam, ext = camera_from_calib(json.loads(out.read_text()), str(out))
    np.testing.assert_allclose(ext.matrix.numpy(), T, atol=1e-12)
    # project a point with OpenCV (independent reference, distortion included)
    p = (np.linalg.inv(T) @ [0.4, -0.3, 5.0, 1.0])[None, :3]  # 5 m in front of the camera
    ref, _ = cv2.projectPoints(p, cv2.Rodrigues(T[:3, :3])[0], T[:3, 3], K, D)
    import torch

    uv, _, _ = cam.project(ext.apply(torch.tensor(p)))
    np.testing.assert_allclose(uv.numpy() - cam.pixel_centre_offset, ref.reshape(1, 2), atol=1e-6)


def test_bad_calibration_files_are_one_line_errors(tmp_path, capsys):
    (tmp_path / "i.yaml").write_text("camera_matrix: {data: [1, 2, 3]}\n")
    (tmp_path / "e.txt").write_text("1 2 3")
    np.savetxt(tmp_path / "mirror.txt", np.diag([1.0, 1, -1, 1]))
    _ros_camera_info(tmp_path / "ok.yaml")
    bad = ["--intrinsics", str(tmp_path / "i.yaml"), "--extrinsics", str(tmp_path / "e.txt"), "o.json"]
    assert calib_main(bad) == 2
    assert "i.yaml: camera_matrix has 3 numbers" in capsys.readouterr().err
    args = ["--intrinsics", str(tmp_path / "ok.yaml"), "--extrinsics"]
    assert calib_main([*args, str(tmp_path / "e.txt"), str(tmp_path / "o.json")]) == 2
    assert "e.txt: expected 7 (x y z qx qy qz qw), 12 or 16 numbers, found 3" in capsys.readouterr().err
    assert calib_main([*args, str(tmp_path / "mirror.txt"), str(tmp_path / "o.json")]) == 2
    err = capsys.readouterr().err
    assert "o.json" in err and "rotation" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o.json").exists()
    (tmp_path / "nosize.json").write_text(json.dumps({"K": K.tolist()}))
    with pytest.raises(ValueError, match="gives no image size; pass width and height"):
        read_intrinsics(tmp_path / "nosize.json")
    with pytest.raises(ValueError, match="direction must be"):
        read_extrinsics(tmp_path / "e.txt", "up")
    with pytest.raises(ValueError, match="only k1 k2 p1 p2"):
        write_calib_json(read_intrinsics(_fisheye(tmp_path)), T, tmp_path / "x.json")


def _fisheye(tmp_path):
    p = tmp_path / "f.json"
    p.write_text(json.dumps({"K": K.tolist(), "width": 640, "height": 480, "dist": [0.1] * 8}))
    return p
