"""LiDAR-only history sweeps of a sequence (fusionnet.data.sweeps)."""

import json

import numpy as np
import pytest
import torch

from fusionnet.data.sequence import Sequence, SequenceWriter
from fusionnet.data.sweeps import FORMAT, sequence_sweeps
from fusionnet.geometry.equirectangular import EquirectangularCamera
from fusionnet.geometry.extrinsics import Extrinsics


def _sequence(tmp_path):
    w = SequenceWriter(tmp_path / "seq", EquirectangularCamera(16, 8), Extrinsics(torch.eye(4, dtype=torch.float64)))
    lidar = {"xyz": np.array([[1.0, 0.0, -0.5]], np.float32)}
    for t in (0.0, 1.0):
        pose = np.eye(4)
        pose[0, 3] = t
        w.add(np.zeros((8, 16, 3), np.uint8), lidar, pose, lidar_time=t, camera_time=t)
    w.close()
    return Sequence(tmp_path / "seq")


def test_sweeps_merge_history_and_frames_in_time_order(tmp_path):
    seq = _sequence(tmp_path)
    assert [(s.time, s.frame) for s in sequence_sweeps(seq)] == [(0.0, 0), (1.0, 1)]
    d = seq.root / "sweeps"
    d.mkdir()
    np.savez(d / "000000.npz", xyz=np.array([[2.0, 0.0, -0.5]], np.float32))
    (d / "manifest.json").write_text(
        json.dumps({"format": FORMAT, "sweeps": [{"time": 0.5, "pose": np.eye(4).tolist(), "lidar": "000000.npz"}]})
    )
    sw = sequence_sweeps(seq)
    assert [(s.time, s.frame) for s in sw] == [(0.0, 0), (0.5, None), (1.0, 1)]
    assert sw[1].points.shape == (1, 3)


@pytest.mark.parametrize(
    "manifest, message",
    [
        ({"format": "other", "sweeps": []}, "not a fusionnet-sweeps"),
        ({"format": FORMAT, "sweeps": [{"time": 0.5}]}, "needs 'time'"),
        ({"format": FORMAT, "sweeps": [{"time": "x", "pose": [], "lidar": "a.npz"}]}, "number of seconds"),
        ({"format": FORMAT, "sweeps": [{"time": 0.5, "pose": [[1]], "lidar": "a.npz"}]}, "4x4"),
        ({"format": FORMAT, "sweeps": [{"time": 0.5, "pose": np.eye(4).tolist(), "lidar": "a.npz"}]}, "missing file"),
    ],
)
def test_bad_sweeps_manifest_names_the_file(tmp_path, manifest, message):
    seq = _sequence(tmp_path)
    (seq.root / "sweeps").mkdir()
    (seq.root / "sweeps" / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises((ValueError, FileNotFoundError), match=message):
        sequence_sweeps(seq)


def test_a_scenario_rendering_not_on_disk_is_rendered_on_first_read(tmp_path):
    """A script that reads a rendering before any evaluation made it (scripts/soak_pipeline.py on a
    fresh clone) gets it rendered, with the manifest the simulator writes; a folder left without a
    manifest (an interrupted render) is replaced."""
    from fusionnet.data.datamodule import ScenarioScenes
    from fusionnet.data.sim.simulate import simulate_sequence

    scenes = ScenarioScenes(scenarios=(2,), cache_dir=str(tmp_path), frames=2, width=64, height=32)
    d = scenes.sequence_dir(2, 7)
    d.mkdir(parents=True)
    (d / "frame_000.npz").write_bytes(b"interrupted")
    frames = scenes.scenario_frames(2, 7)
    assert frames and (d / "manifest.json").is_file()
    ref = tmp_path / "ref"
    simulate_sequence(2, ref, 2, 7, 64, 32, 0.0)
    from fusionnet.data.sequence import Sequence

    expected = Sequence(ref).frames(require_ground_truth=True)
    assert len(frames) == len(expected)
    for a, b in zip(frames, expected, strict=True):
        assert torch.equal(a.gt_range, b.gt_range) and torch.equal(a.points, b.points)
