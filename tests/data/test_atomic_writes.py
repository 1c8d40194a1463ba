"""Sequences and imports are written atomically: a killed run leaves the old complete output or
nothing, an existing folder is refused unless overwrite, which replaces it whole."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from fusionnet.data.frame import Frame
from fusionnet.data.readers.importers import write_frames
from fusionnet.data.sequence import Sequence
from fusionnet.data.sim.simulate import simulate_sequence
from fusionnet.geometry import EquirectangularCamera, Extrinsics


def _frame():
    pts = torch.tensor([[5.0, 0.0, 0.0], [4.0, 1.0, 0.2]])
    return Frame(pts, np.zeros((32, 64, 3), np.uint8), EquirectangularCamera(64, 32), Extrinsics.paper())


def test_refuse_then_replace_whole(tmp_path):
    out = tmp_path / "s"
    simulate_sequence(4, out, frames=1, width=64, height=32)
    (out / "stale.txt").write_text("old")
    with pytest.raises(FileExistsError, match="overwrite"):
        simulate_sequence(4, out, frames=1, width=64, height=32)
    simulate_sequence(4, out, frames=2, width=64, height=32, overwrite=True)
    assert not (out / "stale.txt").exists() and len(Sequence(out)) >= 2
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_import_skips_any_bad_frame_and_is_atomic(tmp_path):
    def bad():
        raise RuntimeError("decoder exploded")

    rep = write_frames([("a", _frame), ("b", bad), ("c", _frame)], tmp_path / "imp", {"name": "imp"})
    assert rep.written == ["a", "c"] and rep.skipped[0][0] == "b" and "RuntimeError" in rep.skipped[0][1]
    assert json.loads((tmp_path / "imp" / "manifest.json").read_text())["skipped"][0]["frame"] == "b"
    with pytest.raises(ValueError, match="no frame could be imported"):
        write_frames([("b", bad)], tmp_path / "none", {"name": "none"})
    assert not (tmp_path / "none").exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    with pytest.raises(FileExistsError):
        write_frames([("a", _frame)], tmp_path / "imp", {"name": "imp"})


@pytest.mark.parametrize("previous", [False, True])
def test_sigkill_during_simulate_leaves_old_output_or_nothing(tmp_path, previous):
    out = tmp_path / "sim"
    if previous:
        simulate_sequence(4, out, frames=1, width=64, height=32)
        old = (out / "manifest.json").read_text()
    exe = os.path.join(os.path.dirname(sys.executable), "fusionnet-simulate")
    cmd = [exe, "scenario=2", f"out={out}", "frames=40", "width=512", "height=256", "overwrite=true",
           "progress=false", f"hydra.run.dir={tmp_path / 'h'}"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while time.time() < deadline and not list(tmp_path.glob(".sim.partial-*/images/*.png")):
        time.sleep(0.1)  # until it is writing frames
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    if previous:
        assert (out / "manifest.json").read_text() == old
        seq = Sequence(out)
        assert len(seq) == len(json.loads(old)["frames"])  # the old complete sequence, every file there
        assert all(seq.load(i).gt_range is not None for i in range(len(seq)))
    else:
        assert not out.exists()


def _kitti_links(src, root, n):
    """A KITTI object folder of ``n`` frames, each a link to frame 000001."""
    for d, ext in (("image_2", "png"), ("velodyne", "bin"), ("calib", "txt")):
        (src / d).mkdir(parents=True)
        for k in range(n):
            os.symlink(root / d / f"000001.{ext}", src / d / f"{k:06d}.{ext}")


@pytest.mark.parametrize("previous", [False, True])
def test_sigkill_during_import_leaves_old_output_or_nothing(tmp_path, previous):
    from fusionnet.data.readers.importers import import_recording
    from tests.conftest import KITTI_ROOT, need

    root = need(KITTI_ROOT)
    _kitti_links(tmp_path / "src", root, 40)  # long enough to be killed midway
    out = tmp_path / "imp"
    if previous:
        _kitti_links(tmp_path / "one", root, 1)
        import_recording("kitti_object", tmp_path / "one", out)
        old = (out / "manifest.json").read_text()
    exe = os.path.join(os.path.dirname(sys.executable), "fusionnet-import")
    proc = subprocess.Popen([exe, "kitti_object", str(tmp_path / "src"), f"out={out}", "--overwrite"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.time() + 60
    while time.time() < deadline and len(list(tmp_path.glob(".imp.partial-*/images/*.png"))) < 2:
        time.sleep(0.05)  # until it is writing frames
    assert proc.poll() is None, "the import finished before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    if previous:
        assert (out / "manifest.json").read_text() == old
        assert len(Sequence(out)) == 1 and Sequence(out).load(0).points.shape[1] == 3
    else:
        assert not out.exists()
