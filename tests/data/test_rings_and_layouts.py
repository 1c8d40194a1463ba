"""Recordings as a new user brings them: camera-cropped KITTI clouds (rings=auto), merged sensors,
calibration files whose stems differ from the clouds', raw-drive calibration lookup, options."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch

from fusionnet.cli.importer import main as import_main
from fusionnet.data.readers.importers import import_recording
from fusionnet.data.readers.kitti import read_kitti_object_frame, write_velodyne_bin
from fusionnet.data.readers.vlp16_sample import read_vlp16_sample
from fusionnet.data.sequence import Sequence
from fusionnet.geometry import NotRings, estimate_rings
from fusionnet.geometry.projection import project_points
from tests.conftest import KITTI_ROOT, VLP16_ROOT, need


def _cropped(frame):
    """The frame's cloud cut to the camera's view, in firing order (what many KITTI tools store)."""
    keep = project_points(frame.points, frame.camera, frame.extrinsics).valid
    return frame.points[keep], frame.intensity[keep], keep


@pytest.mark.parametrize("fid", ["000000", "000002"])
def test_auto_rings_of_a_camera_cropped_kitti_cloud_match_the_full_scan(fid):
    f = read_kitti_object_frame(need(KITTI_ROOT), fid)
    full = estimate_rings(f.points, 64, "scan")
    pts, _, keep = _cropped(f)
    present = torch.unique(full[keep])
    assert 30 < len(present) < 64  # the upper beams miss the image
    with pytest.raises(ValueError, match="found .* rings, expected 64 .*--rings auto"):
        estimate_rings(pts, 64, "scan")
    auto = estimate_rings(pts, "auto", "scan")
    # the same rings, numbered among those present: an independent reference is the full scan
    renumber = torch.full((64,), -1, dtype=torch.long)
    renumber[present] = torch.arange(len(present))
    assert torch.equal(auto, renumber[full[keep]])


def test_elevation_rings_auto_and_merged_sensors_refused():
    f = read_vlp16_sample(need(VLP16_ROOT))
    ok = torch.isfinite(f.points).all(1)
    pts, ring = f.points[ok], f.ring[ok]
    assert torch.equal(estimate_rings(pts, "auto", "elevation"), ring)  # the stored ring field
    assert torch.equal(estimate_rings(pts, 16, "elevation"), ring)
    # a second sensor, tilted 10 degrees and mounted 1 m higher, merged into the same cloud
    c, s = np.cos(np.radians(10)), np.sin(np.radians(10))
    R = torch.tensor([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=pts.dtype)
    merged = torch.cat([pts, pts @ R.T + torch.tensor([0.5, 0.0, 1.0])])
    for n in ("auto", 16, 32):
        with pytest.raises(NotRings, match="merged sensors"):
            estimate_rings(merged, n, "elevation")
    blob = torch.rand(2000, 3) * torch.tensor([20.0, 20, 4]) + torch.tensor([1.0, -10, -2])
    with pytest.raises(NotRings, match="do not form|one ring"):
        estimate_rings(blob, "auto", "elevation")
    with pytest.raises(NotRings, match=r"found \d+ rings, expected 32"):
        estimate_rings(pts, 32, "scan")
    for bad in ((pts, 0, "elevation"), (pts, 16, "nearest"), (torch.full((3, 3), float("nan")), 16, "elevation")):
        with pytest.raises(ValueError) as err:  # a bad argument is no "these are not rings"
            estimate_rings(*bad)
        assert not isinstance(err.value, NotRings)


def test_auto_holdout_falls_back_to_bands_only_when_the_points_are_not_rings(monkeypatch):
    """``data.holdout=auto`` takes elevation bands for a LiDAR without rings, and nothing else: any
    other error (it used to be told apart by the word "rings" in its message) is raised."""
    from fusionnet.data.sources import FrameSource, Rings, holdout_frames

    f = read_vlp16_sample(need(VLP16_ROOT))

    class One(FrameSource):
        rings = Rings("elevation")

        def items(self):
            return [(f.name, lambda: f)]

        def load(self):
            return [f]

    blob = torch.rand(2000, 3) * torch.tensor([20.0, 20, 4]) + torch.tensor([1.0, -10, -2])
    monkeypatch.setattr(f, "points", blob)
    frames, kind = holdout_frames(One(), "auto", 8)
    assert kind == "elevation_bands" and int(frames[0].ring.max()) == 7

    def broken(self, frames):
        raise ValueError("data.rings.n must be a positive integer or auto, got 'many rings'")

    monkeypatch.setattr(Rings, "apply", broken)
    with pytest.raises(ValueError, match="many rings"):
        holdout_frames(One(), "auto", 8)


def test_import_cropped_kitti_with_rings_auto_and_mismatched_calib_stems(tmp_path, capsys):
    root = need(KITTI_ROOT)
    src = tmp_path / "kitti"
    for d in ("image_2", "velodyne", "calib"):
        (src / d).mkdir(parents=True)
    f = read_kitti_object_frame(root, "000000")
    pts, refl, _ = _cropped(f)
    write_velodyne_bin(src / "velodyne" / "0000000000.bin", pts, refl)  # 10-digit cloud stems
    shutil.copy(root / "image_2" / "000000.png", src / "image_2" / "000000.png")  # 6-digit others
    shutil.copy(root / "calib" / "000000.txt", src / "calib" / "000000.txt")
    with pytest.raises(ValueError, match="no frame could be imported.*found 46 rings, expected 64.*--rings auto"):
        import_recording("kitti_object", src, tmp_path / "fixed")  # the stems pair up; 46 of 64 rings present
    assert not (tmp_path / "fixed").exists()
    assert import_main(["kitti_object", str(src), f"out={tmp_path / 'auto'}", "--rings", "auto"]) == 0
    g = Sequence(tmp_path / "auto").load(0)
    assert torch.equal(g.points, pts) and int(g.ring.max()) + 1 == 46
    assert torch.allclose(g.extrinsics.matrix, f.extrinsics.matrix)
    assert import_main(["kitti_object", str(src), f"out={tmp_path / 'x'}", "--rings", "many"]) == 2
    assert "rings must be 'auto' or a number" in capsys.readouterr().err
    assert import_main(["nuscenes", str(src), f"out={tmp_path / 'y'}", "--rings", "auto"]) == 2
    assert "does not take option 'rings'" in capsys.readouterr().err
    (src / "calib" / "000000.txt").rename(src / "calib" / "0000000.txt")
    (src / "calib" / "00000.txt").write_text("")  # two files numbered 0
    with pytest.raises(ValueError, match="several files number 0"):
        read_kitti_object_frame(src, "0000000000")
    (src / "calib" / "00000.txt").unlink()
    (src / "calib" / "0000000.txt").rename(src / "calib" / "000007.txt")
    with pytest.raises(FileNotFoundError, match=r"calib/0000000000.txt \(nor a file numbered 0\)"):
        read_kitti_object_frame(src, "0000000000")


def test_kitti_raw_calibration_lookup_is_reported(tmp_path):
    from tests.data.test_importers import _kitti_raw_layout

    drive = _kitti_raw_layout(tmp_path)
    for name in ("calib_cam_to_cam.txt", "calib_velo_to_cam.txt"):  # beside the drive's data, not above
        (drive.parent / name).rename(drive / name)
    assert import_recording("kitti_raw", drive, tmp_path / "a").written == ["0000000000"]
    elsewhere = tmp_path / "cal"
    elsewhere.mkdir()
    for name in ("calib_cam_to_cam.txt", "calib_velo_to_cam.txt"):
        (drive / name).rename(elsewhere / name)
    with pytest.raises(FileNotFoundError, match=f"looked in {drive.parent}, {drive} .*--calib"):
        import_recording("kitti_raw", drive, tmp_path / "b")
    assert import_recording("kitti_raw", drive, tmp_path / "c", calib=str(elsewhere)).written == ["0000000000"]


def test_a_kitti_raw_drive_takes_a_kitti_object_calibration_text(tmp_path):
    """``--calib`` may name a KITTI object calibration text (P2, R0_rect, Tr_velo_to_cam) or a folder
    of them: the frame is then the object reader's; texts that disagree are refused by name."""
    import shutil

    from fusionnet.data.readers.importers import read_kitti_raw_frame
    from fusionnet.data.readers.kitti import read_kitti_object_frame
    from tests.conftest import KITTI_ROOT
    from tests.data.test_importers import _kitti_raw_layout

    drive = _kitti_raw_layout(tmp_path)
    for name in ("calib_cam_to_cam.txt", "calib_velo_to_cam.txt"):
        (drive.parent / name).unlink()
    objdir = tmp_path / "objcal"
    objdir.mkdir()
    shutil.copy(KITTI_ROOT / "calib" / "000001.txt", objdir / "000001.txt")
    ref = read_kitti_object_frame(KITTI_ROOT, "000001")
    for calib in (objdir, objdir / "000001.txt"):
        f = read_kitti_raw_frame(drive, 0, calib)
        assert torch.allclose(f.extrinsics.matrix, ref.extrinsics.matrix, atol=1e-12)
        assert torch.equal(f.camera.K, ref.camera.K)
    assert import_recording("kitti_raw", drive, tmp_path / "o", calib=str(objdir)).written == ["0000000000"]
    other = (objdir / "000001.txt").read_text().replace("P2: 7.2", "P2: 7.3", 1)
    (objdir / "000002.txt").write_text(other)
    with pytest.raises(ValueError, match="disagree \\(000001.txt vs 000002.txt\\)"):
        read_kitti_raw_frame(drive, 0, objdir)


def test_a_kitti_raw_import_reads_its_calibration_once(tmp_path, monkeypatch):
    """The drive's calibration is read once for the import, not again for every frame (a folder of
    KITTI object texts would otherwise be re-read per frame)."""
    import shutil

    import fusionnet.data.readers.importers as importers
    from tests.data.test_importers import _kitti_raw_layout

    drive = _kitti_raw_layout(tmp_path)
    for sub, ext in (("image_02", "png"), ("velodyne_points", "bin")):
        shutil.copy(drive / sub / "data" / f"0000000000.{ext}", drive / sub / "data" / f"0000000001.{ext}")
    calls = []
    real = importers.read_kitti_calib
    monkeypatch.setattr(importers, "read_kitti_calib", lambda p: calls.append(p) or real(p))
    assert import_recording("kitti_raw", drive, tmp_path / "seq").written == ["0000000000", "0000000001"]
    assert len(calls) == 2  # calib_cam_to_cam.txt and calib_velo_to_cam.txt, once
