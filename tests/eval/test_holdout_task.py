"""The hold-out task is built from ``configs/task/holdout.yaml`` and checks every setting when built,
before any frame is read (the reader's folder need not exist)."""

import pytest
from hydra import compose, initialize_config_dir

from fusionnet.cli.evaluate import build_task
from fusionnet.config import CONFIG_DIR
from fusionnet.data.holdout import Blocks, KeepEvery, LeaveOneOut
from fusionnet.eval.holdout.task import HoldoutEvaluation, IntervalSettings


def _task(*overrides):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=["data=kitti_object", "paths.data_dir=/nonexistent", *overrides])
    return build_task(cfg)


def test_the_task_carries_the_configured_settings():
    t = _task("data.keep_every=2", "data.ring_offset=1", "eval.interval_sectors=4", "eval.interval_range_power=0")
    assert isinstance(t, HoldoutEvaluation) and isinstance(t.intervals, IntervalSettings)
    assert (t.name, t.protocol, t.holdout, t.sensor_gp) == ("kitti_object", KeepEvery(2, 1), "auto", "gp_kitti")
    loo = _task("+data.protocol=leave_one_out", "+data.loo_rings=[1,3]").protocol
    assert loo == LeaveOneOut((1, 3)) and loo.input_rings is None
    assert _task("data.holdout=blocks", "data.block=16").protocol == Blocks(16, 4, 0)
    assert (t.intervals.calibration, t.intervals.sectors, t.intervals.range_power) == ("auto", 4, 0.0)  # fmt: skip


@pytest.mark.parametrize(
    "override, msg",
    [
        ("eval.interval_calibration=bogus", "eval.interval_calibration must be one of"),
        ("eval.interval_sectors=1", "eval.interval_sectors must be an integer >= 2"),
        ("eval.interval_block=0", "eval.interval_block must be an integer >= 1"),
        ("eval.interval_range_power=-1", "eval.interval_range_power must be a number >= 0"),
        ("eval.interval_adaptive=1", "eval.interval_adaptive must be true or false"),
        ("data.keep_every=1", "data.keep_every must be an integer >= 2"),
        ("data.ring_offset=4", "data.ring_offset must lie in \\[0, keep_every = 4\\)"),
        ("+data.protocol=sideways", "unknown hold-out protocol 'sideways'"),
        ("+data.protocol=leave_one_out data.ring_offset=1", "data.ring_offset applies to the keep-every protocol"),
        ("+data.loo_rings=[1,3]", "data.loo_rings applies to the leave_one_out protocol"),
        ("data.holdout=beams", "data.holdout must be one of"),
        ("eval.fit_iters=-2", "eval.fit_iters must be an integer >= 0"),
        ("data.holdout=blocks data.block=1", "data.block must be an integer >= 2"),
        ("data.holdout=blocks +data.protocol=leave_one_out", "data.holdout=blocks takes the keep-every protocol"),
        ("+data.protocol=leave_one_out +data.loo_rings=[1,true]", "data.loo_rings must be a list of ring indices"),
    ],
)
def test_bad_settings_fail_when_the_task_is_built(override, msg):
    with pytest.raises(ValueError, match=msg):
        _task(*override.split())
