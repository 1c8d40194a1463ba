import json
import shutil

import numpy as np
import pytest
import torch

from fusionnet.cli.importer import main as import_main
from fusionnet.data.readers.importers import import_recording, read_kitti_raw_frame
from fusionnet.data.readers.kitti import read_kitti_object_frame
from fusionnet.data.readers.pcd import write_pcd
from fusionnet.data.sequence import Sequence
from fusionnet.geometry import project_to_depth_map
from tests.conftest import KITTI_ROOT, NUSC_ROOT, VLP16_ROOT, need


def test_kitti_object_import_round_trip_with_bad_frame(tmp_path):
    root = need(KITTI_ROOT)
    src = tmp_path / "src"
    shutil.copytree(root, src)
    # a truncated scan: the frame is listed as skipped, the others are imported
    raw = (src / "velodyne" / "000001.bin").read_bytes()
    (src / "velodyne" / "000001.bin").write_bytes(raw[: len(raw) // 2 + 6])
    report = import_recording("kitti_object", src, tmp_path / "seq")
    assert report.written == ["000000", "000002"]
    assert report.skipped[0][0] == "000001" and "truncated" in report.skipped[0][1]
    seq = Sequence(tmp_path / "seq")
    assert len(seq) == 2 and seq.manifest["skipped"][0]["frame"] == "000001"
    f = seq.load(1)
    orig = read_kitti_object_frame(root, "000002")
    assert torch.equal(f.points, orig.points)
    # per-frame calibration survives (frame 000000 has another drive's calibration)
    d_seq = project_to_depth_map(f.points, seq.camera_of(1), seq.extrinsics_of(1))
    assert torch.allclose(d_seq, project_to_depth_map(orig.points, orig.camera, orig.extrinsics))
    assert seq.camera_of(0).K[0, 0] != seq.camera_of(1).K[0, 0]
    assert f.ring is not None and int(f.ring.max()) == 63


def test_nuscenes_and_vlp16_import(tmp_path):
    rep = import_recording("nuscenes", need(NUSC_ROOT), tmp_path / "n")
    assert len(rep.written) == 6 and not rep.skipped
    seq = Sequence(tmp_path / "n")
    from fusionnet.data.readers.nuscenes import read_nuscenes_sample

    assert len(seq) == 6 and len({seq.camera_of(i).K[0, 0].item() for i in range(6)}) > 1
    for i, cam in enumerate(rep.written):  # each frame keeps its own camera's calibration
        ref = read_nuscenes_sample(need(NUSC_ROOT), cam)
        assert torch.equal(seq.camera_of(i).K, ref.camera.K)
        assert torch.allclose(seq.extrinsics_of(i).matrix, ref.extrinsics.matrix)
    rep = import_recording("vlp16_sample", need(VLP16_ROOT), tmp_path / "v")
    assert rep.written == ["vlp16_sample"] and int(Sequence(tmp_path / "v").load(0).ring.max()) == 15


def _kitti_raw_layout(tmp_path):
    """A KITTI raw drive folder built from the object frame 000001 (same 2011_09_26 calibration)."""
    root = need(KITTI_ROOT)
    date = tmp_path / "2011_09_26"
    drive = date / "2011_09_26_drive_0001_sync"
    (drive / "image_02" / "data").mkdir(parents=True)
    (drive / "velodyne_points" / "data").mkdir(parents=True)
    shutil.copy(root / "image_2" / "000001.png", drive / "image_02" / "data" / "0000000000.png")
    shutil.copy(root / "velodyne" / "000001.bin", drive / "velodyne_points" / "data" / "0000000000.bin")
    cal = {}
    for line in (root / "calib" / "000001.txt").read_text().splitlines():
        if ":" in line:
            k, v = line.split(":", 1)
            cal[k] = v.split()
    tr = np.array(cal["Tr_velo_to_cam"], dtype=float).reshape(3, 4)
    (date / "calib_velo_to_cam.txt").write_text(
        "calib_time: 15-Mar-2012 11:37:16\nR: "
        + " ".join(map(str, tr[:, :3].ravel()))
        + "\nT: "
        + " ".join(map(str, tr[:, 3]))
        + "\n"
    )
    (date / "calib_cam_to_cam.txt").write_text(
        "calib_time: 09-Jan-2012 13:57:47\nR_rect_00: "
        + " ".join(cal["R0_rect"])
        + "\nP_rect_02: "
        + " ".join(cal["P2"])
        + "\n"
    )
    return drive


def test_kitti_raw_reader_matches_object_reader(tmp_path):
    drive = _kitti_raw_layout(tmp_path)
    f = read_kitti_raw_frame(drive, 0)
    ref = read_kitti_object_frame(need(KITTI_ROOT), "000001")
    assert torch.allclose(f.extrinsics.matrix, ref.extrinsics.matrix, atol=1e-12)
    assert torch.allclose(f.camera.K, ref.camera.K)
    rep = import_recording("kitti_raw", drive, tmp_path / "seq")
    assert rep.written == ["0000000000"]
    (drive.parent / "calib_velo_to_cam.txt").write_text("calib_time: x\n")
    with pytest.raises(ValueError, match="Tr_velo_to_cam"):
        read_kitti_raw_frame(drive, 0)


def test_pcd_folder_import_and_cli_errors(tmp_path, capsys):
    src = tmp_path / "pcd"
    src.mkdir()
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(2, 10, 500), rng.uniform(-2, 2, 500), rng.uniform(-0.5, 1, 500)].astype(np.float32)
    write_pcd(src / "a.pcd", {"x": pts[:, 0], "y": pts[:, 1], "z": pts[:, 2]}, "binary")
    write_pcd(src / "b.pcd", {"x": pts[:, 0], "y": pts[:, 1], "z": pts[:, 2]}, "ascii")
    import cv2

    cv2.imwrite(str(src / "a.png"), np.zeros((48, 64, 3), np.uint8))
    (src / "b.jpg").write_bytes(b"not an image")
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [0, 0, -1], [1, 0, 0]]
    calib = {"K": [[50, 0, 32], [0, 50, 24], [0, 0, 1]], "width": 64, "height": 48, "lidar_to_camera": T.tolist()}
    (src / "calib.json").write_text(json.dumps(calib))
    rep = import_recording("pcd", src, tmp_path / "seq")
    assert rep.written == ["a.pcd"] and rep.skipped[0][0] == "b.pcd" and "does not decode" in rep.skipped[0][1]
    assert import_main(["pcd", str(src), f"out={tmp_path / 'seq2'}"]) == 0
    assert "skipped b.pcd" in capsys.readouterr().out
    (src / "calib.json").write_text(json.dumps({"K": calib["K"]}))
    assert import_main(["pcd", str(src), f"out={tmp_path / 'seq3'}"]) == 2  # a user error (README: exit 2)
    err = capsys.readouterr().err
    assert "missing key 'width'" in err and err.count("\n") == 1
    assert import_main(["kitti_object", str(tmp_path / "nowhere"), "out=x"]) == 2
    assert capsys.readouterr().err.startswith("fusionnet-import: error: ")


def test_the_command_is_one_line_on_ctrl_c_and_on_a_full_disk(tmp_path, monkeypatch, capsys):
    import errno

    import fusionnet.data.readers.importers as importers

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "seq" / "frame.npz"))

    (tmp_path / "calib.json").write_text("{}")  # the command checks that it is there before reading
    monkeypatch.setattr(importers, "import_recording", interrupted)
    assert import_main(["pcd", str(tmp_path), f"out={tmp_path / 'seq'}"]) == 130
    assert capsys.readouterr().err == "fusionnet-import: interrupted\n"
    monkeypatch.setattr(importers, "import_recording", full)
    assert import_main(["pcd", str(tmp_path), f"out={tmp_path / 'seq'}"]) == 1
    assert (
        capsys.readouterr().err
        == f"fusionnet-import: error: {tmp_path / 'seq' / 'frame.npz'}: No space left on device\n"
    )


def test_the_command_lists_every_reader():
    from fusionnet.cli.importer import FORMAT_NAMES
    from fusionnet.data.readers.importers import FORMATS

    assert tuple(sorted(FORMATS)) == FORMAT_NAMES


def test_rings_auto_on_a_lidar_without_rings_stores_none_and_says_so(tmp_path, capsys):
    """``--rings auto`` where the returns form no rings (uniformly random elevations): the frames
    are stored without a ring field and the summary says the hold-out uses elevation bands; an
    explicit beam count still refuses the frame."""
    src = tmp_path / "pcd"
    src.mkdir()
    rng = np.random.default_rng(1)
    n = 4000
    az, el = rng.uniform(-0.6, 0.6, n), rng.uniform(-0.3, 0.3, n)
    pts = (np.c_[np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)] * 8).astype(np.float32)
    write_pcd(src / "a.pcd", {"x": pts[:, 0], "y": pts[:, 1], "z": pts[:, 2]}, "binary")
    import cv2

    cv2.imwrite(str(src / "a.png"), np.zeros((48, 64, 3), np.uint8))
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [0, 0, -1], [1, 0, 0]]
    calib = {"K": [[50, 0, 32], [0, 50, 24], [0, 0, 1]], "width": 64, "height": 48, "lidar_to_camera": T.tolist()}
    (src / "calib.json").write_text(json.dumps(calib))
    assert import_main(["pcd", str(src), f"out={tmp_path / 'auto'}", "--rings", "auto"]) == 0
    assert "1 frames have no rings (--rings auto found none)" in capsys.readouterr().out
    assert Sequence(tmp_path / "auto").load(0).ring is None
    with pytest.raises(ValueError, match="no frame could be imported.*rings"):
        import_recording("pcd", src, tmp_path / "sixteen", rings="16")
