"""DGP scenes: a scene built from a KITTI frame must project exactly as KITTI's own reader does."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from fusionnet.data.readers.cloud import quaternion_matrix
from fusionnet.data.readers.dgp import read_dgp_scene
from fusionnet.data.readers.importers import import_recording
from fusionnet.data.readers.kitti import read_kitti_object_frame
from fusionnet.data.sequence import Sequence
from fusionnet.geometry import estimate_rings, project_to_depth_map
from fusionnet.geometry.projection import project_points
from tests.conftest import KITTI_ROOT, need


def _pose(T):
    qx, qy, qz, qw = Rotation.from_matrix(T[:3, :3]).as_quat()
    return {"translation": dict(zip("xyz", T[:3, 3].tolist(), strict=True)),
            "rotation": {"qx": qx, "qy": qy, "qz": qz, "qw": qw}}  # fmt: skip


def _scene(tmp_path, fid="000001"):
    """A DGP scene of one sample from KITTI frame ``fid``, the sensors at arbitrary poses on the car."""
    f = read_kitti_object_frame(need(KITTI_ROOT), fid)
    root = tmp_path / "scene_a"
    for d in ("point_cloud/LIDAR", "rgb/CAMERA_01", "calibration"):
        (root / d).mkdir(parents=True)
    rng = np.random.default_rng(4)
    T_lidar = np.eye(4)
    T_lidar[:3, :3] = Rotation.from_rotvec(rng.normal(0, 0.3, 3)).as_matrix()
    T_lidar[:3, 3] = rng.normal(0, 2, 3)
    T_cam = T_lidar @ np.linalg.inv(f.extrinsics.matrix.numpy())  # so that inv(T_cam) T_lidar = KITTI's
    ring = estimate_rings(f.points, 64, "scan").numpy()
    cloud = np.c_[f.points.numpy(), f.intensity.numpy(), ring]
    np.savez_compressed(root / "point_cloud/LIDAR/1000.npz", data=cloud)
    shutil.copy(need(KITTI_ROOT) / "image_2" / f"{fid}.png", root / "rgb/CAMERA_01/1000.png")
    K = f.camera.K.numpy()
    intr = {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2], "skew": 0.0}
    calib = {"names": ["CAMERA_01", "LIDAR"], "intrinsics": [intr, {}], "extrinsics": [_pose(T_cam), _pose(T_lidar)]}
    (root / "calibration/c0ffee.json").write_text(json.dumps(calib))
    data = [
        {"id": {"name": "LIDAR"}, "key": "k1", "datum": {"point_cloud": {
            "filename": "point_cloud/LIDAR/1000.npz", "point_format": ["X", "Y", "Z", "INTENSITY", "RING"]}}},
        {"id": {"name": "CAMERA_01"}, "key": "k2", "datum": {"image": {"filename": "rgb/CAMERA_01/1000.png"}}},
    ]  # fmt: skip
    scene = {"name": "a", "samples": [{"datum_keys": ["k1", "k2"], "calibration_key": "c0ffee"}], "data": data}
    (root / "scene_5ca1ab1e.json").write_text(json.dumps(scene))
    return root, f


def test_quaternion_matches_scipy():
    for q in np.random.default_rng(0).normal(size=(50, 4)):
        qx, qy, qz, qw = q / np.linalg.norm(q)
        ref = Rotation.from_quat([qx, qy, qz, qw]).as_matrix()
        np.testing.assert_allclose(quaternion_matrix(qw, qx, qy, qz), ref, atol=1e-12)
    with pytest.raises(ValueError, match="no direction"):
        quaternion_matrix(0, 0, 0, 0)


def test_dgp_scene_projects_as_kitti(tmp_path):
    root, ref = _scene(tmp_path)
    ((name, load),) = read_dgp_scene(root)
    f = load()
    assert torch.equal(f.points, ref.points) and torch.equal(f.intensity, ref.intensity)
    # KITTI's rotation is orthonormal to ~1e-8 only, a quaternion is exactly so
    torch.testing.assert_close(f.extrinsics.matrix, ref.extrinsics.matrix, atol=1e-6, rtol=0)
    # the continuous projections agree; a depth map can differ in the odd pixel, where a return
    # within 1e-8 of a pixel border lands on the other side (2 of 18,600 with scipy 1.17)
    p, p_ref = project_points(f.points, f.camera, f.extrinsics), project_points(ref.points, ref.camera, ref.extrinsics)
    assert torch.equal(p.valid, p_ref.valid) and int(p.valid.sum()) > 15000
    torch.testing.assert_close(p.uv[p.valid], p_ref.uv[p.valid], atol=1e-3, rtol=0)  # float32 px (ulp 6e-5 at 1000)
    torch.testing.assert_close(p.depth[p.valid], p_ref.depth[p.valid], atol=1e-5, rtol=1e-6)
    d = project_to_depth_map(f.points, f.camera, f.extrinsics)
    d_ref = project_to_depth_map(ref.points, ref.camera, ref.extrinsics)
    same = (d - d_ref).abs() <= 1e-4
    assert (d > 0).sum() > 15000 and int((~same).sum()) <= 5
    assert torch.equal(f.ring, estimate_rings(ref.points, 64, "scan"))
    rep = import_recording("dgp", root, tmp_path / "seq")
    assert rep.written == ["sample00000"]
    g = Sequence(tmp_path / "seq").load(0)
    assert torch.equal(g.ring, f.ring) and torch.equal(g.points, ref.points)


def test_dgp_damage_names_the_file(tmp_path):
    root, _ = _scene(tmp_path)
    ((name, load),) = read_dgp_scene(root, camera="CAMERA_09")
    with pytest.raises(ValueError, match=r"scene_5ca1ab1e.json: samples\[0\]: no image datum named 'CAMERA_09'"):
        load()
    calib = json.loads((root / "calibration/c0ffee.json").read_text())
    calib["names"] = ["CAMERA_01"]
    (root / "calibration/c0ffee.json").write_text(json.dumps(calib))
    with pytest.raises(ValueError, match=r"c0ffee.json: .*no calibration for sensor 'LIDAR'"):
        read_dgp_scene(root)[0][1]()
    (root / "point_cloud/LIDAR/1000.npz").write_bytes(b"PK\x03\x04 broken")
    (root / "calibration/c0ffee.json").write_text("{")
    with pytest.raises(ValueError, match="c0ffee.json: not valid JSON"):
        read_dgp_scene(root)[0][1]()
    shutil.rmtree(root / "calibration")
    with pytest.raises(ValueError, match="no frame could be imported.*c0ffee.json"):
        import_recording("dgp", root, tmp_path / "s")
    (root / "scene_5ca1ab1e.json").write_text(json.dumps({"samples": 3, "data": []}))
    with pytest.raises(ValueError, match="scene_5ca1ab1e.json"):
        read_dgp_scene(root)
