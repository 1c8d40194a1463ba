import numpy as np
import pytest
import torch

from fusionnet.data.readers.kitti import read_kitti_calib, read_kitti_object_frame, read_velodyne_bin
from fusionnet.geometry import project_points, project_to_depth_map
from tests.conftest import KITTI_ROOT, need


def _devkit_uv(root, frame):
    """KITTI devkit recipe in plain numpy: uv ~ P2 * R0_rect * Tr_velo_to_cam * [x y z 1]."""
    cal = {}
    for line in (root / "calib" / f"{frame}.txt").read_text().splitlines():
        if ":" in line:
            k, v = line.split(":", 1)
            cal[k] = np.array(v.split(), dtype=np.float64)
    P2 = cal["P2"].reshape(3, 4)
    R0 = np.eye(4)
    R0[:3, :3] = cal["R0_rect"].reshape(3, 3)
    Tr = np.eye(4)
    Tr[:3] = cal["Tr_velo_to_cam"].reshape(3, 4)
    scan = np.fromfile(root / "velodyne" / f"{frame}.bin", dtype=np.float32).reshape(-1, 4)
    X = np.c_[scan[:, :3].astype(np.float64), np.ones(len(scan))]
    h = (P2 @ R0 @ Tr @ X.T).T
    return h[:, :2] / h[:, 2:3], h[:, 2]


@pytest.mark.parametrize("frame", ["000000", "000001", "000002"])
def test_projection_equals_devkit(frame):
    root = need(KITTI_ROOT)
    f = read_kitti_object_frame(root, frame)
    uv_ref, w = _devkit_uv(root, frame)
    pr = project_points(f.points.double(), f.camera, f.extrinsics)
    in_ref = (
        (w > 1e-3)
        & (uv_ref[:, 0] >= -0.5)
        & (uv_ref[:, 0] < f.camera.width - 0.5)
        & (uv_ref[:, 1] >= -0.5)
        & (uv_ref[:, 1] < f.camera.height - 0.5)
    )
    assert in_ref.sum() >= 10_000
    ok = pr.valid.numpy()
    assert (ok == in_ref).mean() > 0.9999
    both = ok & in_ref
    np.testing.assert_allclose(pr.uv.numpy()[both], uv_ref[both], atol=1e-6)
    # the camera depth is the rectified z (the devkit's homogeneous w minus P2's tiny z offset)
    depth = project_to_depth_map(f.points, f.camera, f.extrinsics)
    assert depth.shape == (f.camera.height, f.camera.width) and (depth > 0).sum() > 10_000


def test_truncated_bin_and_missing_key(tmp_path):
    root = need(KITTI_ROOT)
    raw = (root / "velodyne" / "000000.bin").read_bytes()
    (tmp_path / "t.bin").write_bytes(raw[: 1000 * 16 + 6])
    with pytest.raises(ValueError, match="truncated"):
        read_velodyne_bin(tmp_path / "t.bin")
    pts, refl = read_velodyne_bin(root / "velodyne" / "000000.bin")
    assert pts.shape == (115384, 3) and refl.shape == (115384,) and pts.dtype == torch.float32
    for d in ("image_2", "velodyne", "calib"):
        (tmp_path / d).mkdir()
    (tmp_path / "image_2" / "000000.png").write_bytes((root / "image_2" / "000000.png").read_bytes())
    (tmp_path / "velodyne" / "000000.bin").write_bytes(raw)
    text = (root / "calib" / "000000.txt").read_text().splitlines()
    (tmp_path / "calib" / "000000.txt").write_text("\n".join(line for line in text if not line.startswith("Tr_velo")))
    with pytest.raises(ValueError, match="Tr_velo_to_cam"):
        read_kitti_object_frame(tmp_path, "000000")
    (tmp_path / "image_2" / "000000.png").write_bytes(b"not a png")
    with pytest.raises(ValueError, match="does not decode"):
        read_kitti_object_frame(tmp_path, "000000")
    with pytest.raises(FileNotFoundError):
        read_kitti_calib(tmp_path / "nope.txt")


def test_a_p2_below_the_diagonal_names_the_file(tmp_path):
    """A P2 whose intrinsic block has an entry below the diagonal is refused naming the calib file."""
    root = need(KITTI_ROOT)
    for d in ("image_2", "velodyne", "calib"):
        (tmp_path / d).mkdir()
        for f in (root / d).glob("000000.*"):
            (tmp_path / d / f.name).write_bytes(f.read_bytes())
    lines = (root / "calib" / "000000.txt").read_text().splitlines()
    for i, line in enumerate(lines):
        if line.startswith("P2:"):
            v = line.split()[1:]
            v[4] = "5.0"  # row 1, column 0: below the diagonal
            lines[i] = "P2: " + " ".join(v)
    (tmp_path / "calib" / "000000.txt").write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=r"calib/000000.txt: P2: K is not a valid intrinsic matrix") as e:
        read_kitti_object_frame(tmp_path, "000000")
    assert "\n" not in str(e.value)
