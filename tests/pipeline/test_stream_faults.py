"""The stream-fault contract of the Pipeline (docs/stream_faults.md): one test per row."""

import math
from dataclasses import replace

import numpy as np
import pytest
import torch
import yaml

from fusionnet import Pipeline
from fusionnet.config import CONFIG_DIR
from fusionnet.data.sequence import Sequence
from fusionnet.data.sim.simulate import simulate_sequence
from fusionnet.data.sweeps import render_history, sequence_stream
from fusionnet.fsd.stream import StreamGuard, StreamSettings, image_fault


@pytest.fixture(scope="module")
def stream(tmp_path_factory):
    root = simulate_sequence(3, tmp_path_factory.mktemp("s") / "s3", frames=6, width=128, height=64)
    render_history(root)
    return list(sequence_stream(Sequence(root)))


def pipeline(stream, frames: int) -> Pipeline:
    """A pipeline that has run the first ``frames`` frames cleanly."""
    f0 = stream[0][1]
    pipe = Pipeline(f0.camera, f0.extrinsics, h_l=f0.h_l, h_c=f0.h_c)
    for _, f, history in stream[:frames]:
        assert pipe.run(f, history).status.ok
    return pipe


def bank(pipe: Pipeline) -> int:
    return len(pipe.online.detector._x)


def test_clean_stream_is_ok_and_settings_match_the_yaml(stream):
    pipe = pipeline(stream, 3)
    assert pipe.step.stream == StreamSettings()
    node = yaml.safe_load((CONFIG_DIR / "ogm" / "default.yaml").read_text())["online"]["stream"]
    assert StreamSettings.of(node) == StreamSettings()
    with pytest.raises(ValueError, match="unknown stream setting"):
        StreamSettings.of({"min_return": 3})
    with pytest.raises(ValueError, match="stream.dark"):
        StreamSettings(dark=250)
    with pytest.raises(ValueError, match="stream.min_returns"):
        StreamSettings(min_returns=0)


def test_time_going_back_resets_the_memories_not_the_detector(stream):
    pipe = pipeline(stream, 3)
    assert len(pipe.online.memory) > 1
    detector, n_bank = pipe.online.detector, bank(pipe)
    _, f, history = stream[3]
    out = pipe.run(replace(f, lidar_time=f.lidar_time - 100.0), [])
    assert "clock reset" in out.status.reset and not out.status.ok
    assert len(pipe.online.memory) == 1 and len(pipe.online.image_memory) == 1  # the new frame's only
    assert pipe.online.detector.trained and out.status.learned
    assert pipe.online.detector is detector and bank(pipe) == n_bank + 1  # the place has not changed


def test_a_repeated_frame_is_not_added_or_learnt_twice(stream):
    pipe = pipeline(stream, 3)
    n, m, b = len(pipe.online.memory), len(pipe.online.image_memory), bank(pipe)
    out = pipe.run(stream[2][1], [])
    assert out.status.sweep == "repeated" and not out.status.learned
    assert (len(pipe.online.memory), len(pipe.online.image_memory), bank(pipe)) == (n, m, b)


def test_a_late_sweep_joins_the_memory_at_its_time(stream):
    f0 = stream[0][1]
    pipe = Pipeline(f0.camera, f0.extrinsics, h_l=f0.h_l, h_c=f0.h_c)
    for _, f, _ in stream[:3]:
        pipe.run(f, [])  # the history sweeps have not arrived yet
    late = stream[2][2][-1]  # the last sweep before frame 2
    assert stream[1][1].lidar_time < late.time < stream[2][1].lidar_time
    n = len(pipe.online.memory)
    pipe.add_sweep(late.points, late.time, late.pose)
    times = [it[0] for it in pipe.online.memory._items]
    assert len(times) == n + 1 and times == sorted(times) and late.time in times
    assert pipe.add_sweep(late.points, late.time, late.pose) >= 0  # the same sweep again: dropped
    out = pipe.run(*stream[3][1:])
    assert out.status.dropped and "repeats" in out.status.dropped[0]


def test_a_sweep_late_beyond_the_window_is_dropped(stream):
    pipe = pipeline(stream, 3)
    n = len(pipe.online.memory)
    old = pipe.online.last_time - pipe.online.memory.window - 1.0
    pipe.add_sweep(stream[0][1].points, old, stream[0][1].pose)
    assert len(pipe.online.memory) == n
    out = pipe.run(*stream[3][1:])
    assert any("late beyond" in d for d in out.status.dropped)


def test_a_nan_pose_feeds_nothing_and_marks_the_memory_unknown(stream):
    pipe = pipeline(stream, 3)
    b = bank(pipe)
    _, f, history = stream[3]
    bad = np.full((4, 4), np.nan)
    out = pipe.run(replace(f, pose=bad), [replace(history[0], pose=bad), *history[1:]])
    assert out.status.pose == "invalid" and not out.status.learned
    assert float(out.memory.abs().max()) == 0 and float(out.fusion_sources["image_memory"].abs().max()) == 0
    times = [it[0] for it in pipe.online.memory._items]
    assert bank(pipe) == b and history[0].time not in times and f.lidar_time not in times
    assert history[-1].time in times  # the good sweeps joined
    assert any("pose not finite" in d for d in out.status.dropped)
    assert pipe.run(*stream[4][1:]).status.ok  # the next good pose goes on


def _shifted(f, history, shift):
    moved = [replace(w, pose=shift @ w.pose) for w in history]
    return replace(f, pose=shift @ f.pose, camera_pose=shift @ f.camera_pose), moved


def test_a_pose_jump_resets_the_memories_and_the_detector_starts_over(stream):
    """After a relocalisation the pipeline is a new one: the jumped frame and the frames after it
    give exactly the outputs of a pipeline that starts at the jumped frame."""
    pipe = pipeline(stream, 3)
    before = pipe.online.detector
    f0 = stream[0][1]
    fresh = Pipeline(f0.camera, f0.extrinsics, h_l=f0.h_l, h_c=f0.h_c)
    shift = np.eye(4)
    shift[:3, 3] = (5.0, 0.0, 0.0)
    for k in (3, 4, 5):
        f, history = _shifted(stream[k][1], stream[k][2], shift)
        out = pipe.run(f, history if k > 3 else stream[3][2])  # the sweeps before the jump moved smoothly
        ref = fresh.run(f, history if k > 3 else [])
        if k == 3:
            assert "jumped" in out.status.reset and len(pipe.online.memory) == 1
            assert pipe.online.detector is not before and pipe.online.detector.trained
        for name in ("depth", "variance", "memory", "p_image", "p_free", "free", "zone"):
            a, b = getattr(out, name), getattr(ref, name)
            assert torch.equal(torch.nan_to_num(a, 9e9), torch.nan_to_num(b, 9e9)), (k, name)


def test_fast_smooth_motion_is_no_jump():
    def at(t, extra_turn=0.0, sideways=0.0):  # 20 m/s and 1 rad/s, braking at 5 m/s^2
        pose = np.eye(4)
        a = 1.0 * t + extra_turn
        pose[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
        pose[0, 3], pose[1, 3] = 20 * t - 2.5 * t * t, sideways
        return pose

    g = StreamGuard()
    for k in range(20):
        assert g.jump(0.1 * k, at(0.1 * k)) == ""
        g.accept(0.1 * k, at(0.1 * k))
    assert g.jump(2.0, at(2.0)) == ""
    assert "jumped" in g.jump(2.0, at(2.0, sideways=1.5))  # where the motion puts it, but 1.5 m aside
    assert "turned" in g.jump(2.0, at(2.0, extra_turn=math.radians(40)))


def test_vibration_over_a_gap_is_no_turn():
    """The turn rate from two poses a sweep apart carries the platform's vibration (0.8 deg at 6 Hz,
    as the scenarios'); over a 2 s gap in the sweeps that rate is no prediction to hold a pose to."""
    g = StreamGuard()

    def pose(t):
        a = math.radians(0.8) * math.sin(2 * math.pi * 6.1 * t)
        p = np.eye(4)
        p[:3, :3] = [[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]]
        p[0, 3] = t
        return p

    for k in range(40):  # 40 Hz sweeps
        assert g.jump(0.025 * k, pose(0.025 * k)) == ""
        g.accept(0.025 * k, pose(0.025 * k))
    assert g.jump(2.975, pose(2.975)) == ""  # was "pose turned 1 deg in 2.000 s": a false reset


@pytest.mark.parametrize("kind", ["empty", "nan", "few"])
def test_a_blind_sweep_gives_no_depth_no_memory_and_no_lesson(stream, kind):
    pipe = pipeline(stream, 3)
    n, b = len(pipe.online.memory), bank(pipe)
    _, f, _ = stream[3]
    pts = {"empty": torch.zeros(0, 3), "nan": torch.full((5000, 3), float("nan")), "few": f.points[:20]}[kind]
    out = pipe.run(replace(f, points=pts), [])
    assert out.status.sweep == ("none" if kind != "few" else "blind") and not out.status.learned
    assert bool(torch.isnan(out.depth).all()) and float(out.fusion_sources["depth"].abs().max()) == 0
    assert len(pipe.online.memory) == n and bank(pipe) == b
    assert float(out.memory.abs().max()) > 0  # the earlier sweeps still count
    none = pipe(f.rgb, None, time=f.lidar_time + 0.1, pose=f.pose)
    assert none.status.sweep == "none"


@pytest.mark.parametrize("value,kind", [(0, "black"), (255, "saturated"), (128, "flat")])
def test_an_unusable_image_does_not_teach_the_detector(stream, value, kind):
    pipe = pipeline(stream, 3)
    b, m = bank(pipe), len(pipe.online.image_memory)
    _, f, history = stream[3]
    out = pipe.run(replace(f, rgb=np.full_like(f.rgb, value)), history)
    assert out.status.image == kind and not out.status.learned
    floor = out.zone >= 0
    assert bool((out.p_image[floor] == 0.5).all()) and float(out.fusion_sources["image"].abs().max()) == 0
    assert bank(pipe) == b and len(pipe.online.image_memory) == m
    assert image_fault(f.rgb, StreamSettings()) == ""


def test_a_dropped_sweep_widens_the_age_instead_of_leaving_a_hole(stream):
    full, dropped = pipeline(stream, 3), pipeline(stream, 3)
    _, f, history = stream[3]
    age_full = full.run(f, history).grid.age
    out = dropped.run(f, [])  # the sweeps between the frames never came
    t2 = stream[2][1].lidar_time
    warped = dropped.online.memory.warped(f.pose, f.lidar_time)
    (g2,) = next(g for a, _, g in warped if abs(a - (f.lidar_time - t2)) < 1e-9)
    seen = g2 != 0  # what the previous frame's sweep saw, where it lies now
    assert int(seen.sum()) > 100
    assert bool((out.grid.age[seen] <= f.lidar_time - t2 + 1e-6).all())  # older evidence, not none
    assert bool((out.grid.age >= age_full).all())  # only older


def test_returns_at_the_origin_are_no_returns(stream):
    a, b, c = pipeline(stream, 2), pipeline(stream, 2), pipeline(stream, 2)
    _, f, history = stream[2]
    zeros = torch.zeros(500, 3)
    clean = a.run(f, history)
    called = b(f.rgb, torch.cat((f.points, zeros)), time=f.lidar_time, pose=f.pose, sweeps=history)
    padded = [replace(w, points=torch.cat((w.points, zeros))) for w in history]
    ran = c.run(replace(f, points=torch.cat((zeros, f.points))), padded)  # a sequence's frame and its sweeps
    for out in (called, ran):
        assert torch.equal(clean.p_free, out.p_free) and torch.equal(clean.sparse, out.sparse)
        assert torch.equal(clean.grid.log_odds, out.grid.log_odds)


def test_status_summary_reads_as_one_line():
    from fusionnet.fsd.stream import FrameStatus

    s = FrameStatus(sweep="blind", learned=False, reset="pose jumped 5.00 m", dropped=("at 1.000 s: blind",))
    assert s.summary() == ("memory reset (pose jumped 5.00 m), sweep blind, detector did not learn, "
                           "1 sweep(s) dropped (at 1.000 s: blind)")  # fmt: skip
    assert FrameStatus().summary() == "ok" and FrameStatus().as_dict()["learned"] is True
