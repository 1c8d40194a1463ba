"""``fusionnet-run`` (resumable per-frame outputs) and ``fusionnet-view`` (a Rerun recording, written
headless and read back with the SDK)."""

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from fusionnet.cli.run import main as run_main
from fusionnet.config import shared_data_dir
from fusionnet.data.sim.simulate import simulate_sequence
from fusionnet.data.sweeps import render_history

BIN = os.path.dirname(sys.executable)


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    root = simulate_sequence(6, tmp_path_factory.mktemp("s") / "s6", frames=3, width=96, height=48)
    render_history(root)
    return root


def test_run_writes_frames_and_resumes_to_the_same_files(seq, tmp_path, capsys, monkeypatch):
    one, two = tmp_path / "one", tmp_path / "two"
    monkeypatch.setenv("FUSIONNET_PROGRESS", "lines")
    assert run_main([str(seq), "--out", str(one), "--threads", "1"]) == 0
    assert re.search(r"fusionnet-run \w+: (\d+)/\1 frames, [\d.]+ frames/s", capsys.readouterr().err)  # progress
    monkeypatch.delenv("FUSIONNET_PROGRESS")
    names = sorted(p.name for p in one.glob("*.npz"))
    with np.load(one / names[0]) as a:
        assert json.loads(str(a["status"]))["sweep"] == "used"  # docs/stream_faults.md
    assert len(names) >= 3 and json.loads((one / "run.json").read_text())["fusion"] == "calibrated"
    run_main([str(seq), "--out", str(two), "--frames", "2", "--threads", "2"])  # killed after 2 frames ...
    run_main([str(seq), "--out", str(two), "--threads", "2"])  # ... and resumed
    assert "replayed" in capsys.readouterr().out
    for n in names:
        with np.load(one / n) as a, np.load(two / n) as b:
            assert set(a.files) >= {"p_free", "free", "depth", "variance", "memory", "p_image", "zone"}
            same = [np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f") for k in a.files if k[:3] != "ms_"]
            assert all(same), n  # NaN: the rows above the floor are not densified (Pipeline.depth_start)
            assert 0 <= a["p_free"].min() and a["p_free"].max() <= 1 and a["free"].dtype == bool
    assert not [p for p in two.iterdir() if p.name.startswith(".")]
    with pytest.raises(SystemExit) as e:
        run_main([str(seq), "--out", str(one), "--fusion", "safe"])
    assert e.value.code == 2 and "other settings" in capsys.readouterr().err


def test_run_needs_rig_heights(tmp_path, capsys):
    out = tmp_path / "kitti"
    src = shared_data_dir() / "kitti_object_3frames/data/object/training"
    if not src.is_dir():
        pytest.skip("shared KITTI frames not available")
    subprocess.run([os.path.join(BIN, "fusionnet-import"), "kitti_object", str(src), str(out)], check=True,
                   capture_output=True)  # fmt: skip
    with pytest.raises(SystemExit) as e:
        run_main([str(out), "--out", str(tmp_path / "r")])
    assert e.value.code == 2 and "--h-l" in capsys.readouterr().err
    assert run_main([str(out), "--out", str(tmp_path / "r"), "--h-l", "1.73", "--frames", "1"]) == 0


def _entities(path):
    from rerun.chunk import RrdReader

    return {str(c.entity_path) for c in RrdReader(str(path)).stream()}


@pytest.mark.parametrize("kind", ["scenario", "kitti"])
def test_view_writes_a_recording(seq, tmp_path, kind):
    pytest.importorskip("rerun")
    if kind == "kitti":
        src = shared_data_dir() / "kitti_object_3frames/data/object/training"
        if not src.is_dir():
            pytest.skip("shared KITTI frames not available")
        target = tmp_path / "kitti"
        subprocess.run([os.path.join(BIN, "fusionnet-import"), "kitti_object", str(src), str(target)], check=True,
                       capture_output=True)  # fmt: skip
        extra = ["--h-l", "1.73", "--frames", "1"]
    else:
        target, extra = seq, ["--frames", "2"]
    rrd = tmp_path / "out.rrd"
    res = subprocess.run([os.path.join(BIN, "fusionnet-view"), str(target), "--save", str(rrd), *extra],
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    ents = _entities(rrd)
    want = {"/camera/image", "/camera/lidar", "/world/robot/lidar", "/depth/dense", "/depth/std",
            "/free_space/p_free", "/free_space/decision", "/grid/memory", "/timing/total"}  # fmt: skip
    assert want <= ents, want - ents
