"""``data.ring_offset``: the beam hold-out with another phase of the kept rings (rings ``offset mod
keep_every`` in), through the evaluation task, against ``ring_holdout`` itself."""

import pytest
import torch
from hydra import compose, initialize_config_dir

from fusionnet.config import CONFIG_DIR
from fusionnet.data.holdout import KeepEvery, LeaveOneOut, ring_holdout
from fusionnet.data.readers.kitti import read_kitti_object_frame
from fusionnet.eval.tasks.common import Log
from fusionnet.geometry import estimate_rings
from tests.conftest import KITTI_ROOT, need


def _run_task(cfg, out, log):
    """The task the data config builds (``configs/task/holdout.yaml``), run on its config."""
    from fusionnet.cli.evaluate import build_task, parts_from_config

    return build_task(cfg).run(parts_from_config(cfg), out, log)


def _cfg(*extra):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        return compose(
            "eval",
            overrides=[
                "data=kitti_object",
                "data.frames=[000001]",
                "densifiers=[nearest]",
                "data.sensor_gp=null",
                "eval.figures=false",
                *extra,
            ],
        )


def test_ring_offset_scores_the_other_phase(tmp_path):
    root = need(KITTI_ROOT)
    f = read_kitti_object_frame(root, "000001")
    f.ring = estimate_rings(f.points, 64, "scan")
    counts = {}
    for off in (0, 1):
        res = _run_task(_cfg(f"data.ring_offset={off}"), tmp_path / str(off), Log())
        (row,) = res["rows"]
        split = ring_holdout(f, 4, off)
        assert row["n_points"] == int((split.target > 0).sum())  # the split of that offset was scored
        counts[off] = (row["n_points"], row["rmse"])
    assert counts[0] != counts[1]
    assert "rings 1 mod 4" in (tmp_path / "1" / "results.md").read_text()
    assert torch.equal(ring_holdout(f, 4, 0).sparse, ring_holdout(f, 4).sparse)


@pytest.mark.parametrize("off", ["-1", "4", "1.5", "abc"])  # out of range, not an integer
def test_ring_offset_out_of_range_is_a_clear_error(tmp_path, off):
    need(KITTI_ROOT)
    with pytest.raises(ValueError, match="ring_offset"):
        _run_task(_cfg(f"data.ring_offset={off}"), tmp_path, Log())


def test_holdout_progress_advances_per_method_and_split(monkeypatch):
    """A leave-one-out frame is one split per ring and method: the bar counts them all."""
    import fusionnet.eval.holdout.task as ho
    from fusionnet.densify import MorphologicalDensifier, NearestDensifier

    bars = []

    class Bar:
        def __init__(self, *a, total=None, **k):
            self.total, self.n, self.closed = total, 0, False
            bars.append(self)

        def __iter__(self):  # the frame loop's bar wraps an iterable
            return iter(self._it)

        def update(self, k):
            self.n += k

        def set_postfix_str(self, s):
            pass

        def close(self):
            self.closed = True

    def fake_tqdm(it=None, **k):
        b = Bar(**k)
        b._it = it if it is not None else []
        return b

    monkeypatch.setattr(ho, "tqdm", fake_tqdm)
    f = read_kitti_object_frame(need(KITTI_ROOT), "000001")
    f.ring = estimate_rings(f.points, 64, "scan")
    dens = {"nearest": NearestDensifier(), "ipb": MorphologicalDensifier()}
    rows = ho.evaluate_holdout([f], dens, LeaveOneOut())
    n_splits = len(LeaveOneOut().splits(f))
    (split_bar,) = [b for b in bars if b.total is not None]
    assert split_bar.total == split_bar.n == 2 * n_splits and split_bar.closed
    assert n_splits > 30 and len(rows) == 2


def test_ring_offset_with_leave_one_out_is_refused(tmp_path):
    from tests.conftest import SHARED

    need(SHARED / "vlp16_camera_1frame")
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=["data=vlp16_sample", "densifiers=[nearest]", "+data.ring_offset=1"])
    with pytest.raises(ValueError, match="keep-every protocol"):
        _run_task(cfg, tmp_path, Log())


def test_fill_rows_score_the_gp_mean_alone(tmp_path):
    """``eval.fill_rows``: a fill-mean GP's prior is scored on its own, as evaluating it directly."""
    from hydra.utils import instantiate

    from fusionnet.cli.compose import compose_option
    from fusionnet.eval.holdout.task import evaluate_holdout

    root = need(KITTI_ROOT)
    rows = _run_task(_cfg("data.sensor_gp=gp_kitti", "eval.fill_rows=true"), tmp_path, Log())["rows"]
    by = {r["method"]: r for r in rows}
    # one frame: eval.interval_calibration=auto gives the GP's sector-calibrated row too
    assert set(by) == {"depth:nearest", "depth:gp_kitti", "depth:gp_kitti:scal", "depth:gp_kitti:fill"}
    # what each row is, as fields (no suffix to parse): the densifier run and where its intervals come from
    fields = {(r["densifier"], r["intervals"]) for r in rows}
    assert fields == {("nearest", "model"), ("gp_kitti", "model"), ("gp_kitti", "sector"), ("gp_kitti:fill", "model")}
    f = read_kitti_object_frame(root, "000001")
    f.ring = estimate_rings(f.points, 64, "scan")
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        prior = instantiate(compose_option("densifier", "gp_kitti")).fill_prior
    (ref,) = evaluate_holdout([f], {"fill": prior}, KeepEvery(4), "kitti")
    assert by["depth:gp_kitti:fill"]["rmse"] == pytest.approx(ref["rmse"], rel=1e-6)
    assert by["depth:gp_kitti"]["rmse"] < by["depth:gp_kitti:fill"]["rmse"]  # on KITTI the GP adds to its fill


def test_loo_rings_score_only_those_rings(tmp_path):
    """``data.loo_rings`` through the task: the scored returns are those of the listed rings' splits;
    on the keep-every protocol it is a clear error."""
    from fusionnet.data.holdout import ring_leave_one_out
    from fusionnet.data.readers.vlp16_sample import read_vlp16_sample
    from tests.conftest import VLP16_ROOT

    f = read_vlp16_sample(need(VLP16_ROOT))
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        over = ["data=vlp16_sample", "densifiers=[nearest]", "data.sensor_gp=null", "eval.figures=false"]
        cfg = compose("eval", overrides=[*over, "data.loo_rings=[1,3]"])
    (row,) = _run_task(cfg, tmp_path, Log())["rows"]
    assert row["n_points"] == sum(int((s.target > 0).sum()) for s in ring_leave_one_out(f, [1, 3]))
    assert "rings [1, 3] held out in turn" in (tmp_path / "results.md").read_text()
    with pytest.raises(ValueError, match="loo_rings"):
        _run_task(_cfg("+data.loo_rings=[1]"), tmp_path / "k", Log())
    for bad in ("3", "[1,x]", "[1.5]"):  # not a list of ring indices: a clear error before any densifier runs
        with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
            cfg = compose("eval", overrides=[*over, f"data.loo_rings={bad}"])
        with pytest.raises(ValueError, match="list of ring indices"):
            _run_task(cfg, tmp_path / "b", Log())


@pytest.mark.parametrize(
    "override,match",
    [
        ("eval.interval_calibration=frames", "interval_calibration"),
        ("eval.interval_sectors=1", "interval_sectors"),
        ("eval.interval_range_power=-1", "interval_range_power"),
        ("eval.interval_range_power=far", "interval_range_power"),
    ],
)
def test_bad_interval_calibration_settings_are_clear_errors(tmp_path, override, match):
    need(KITTI_ROOT)
    with pytest.raises(ValueError, match=match):
        _run_task(_cfg(override), tmp_path, Log())


def test_an_intervals_file_for_other_densifiers_is_a_clear_error(tmp_path):
    from fusionnet.metrics.intervals import StudentTIntervals, save_intervals

    need(KITTI_ROOT)
    f = save_intervals(tmp_path / "i.json", {"gp_kitti": StudentTIntervals(0.5, 2.0)})
    with pytest.raises(ValueError, match="none of the densifiers"):
        _run_task(_cfg(f"eval.intervals_file={f}"), tmp_path / "run", Log())


def test_an_intervals_file_of_another_range_power_is_a_clear_error(tmp_path):
    from fusionnet.metrics.intervals import StudentTIntervals, save_intervals

    need(KITTI_ROOT)
    f = save_intervals(tmp_path / "i.json", {"nearest": StudentTIntervals(0.5, 2.0, "none", 0.0)})
    with pytest.raises(ValueError, match="range power"):
        _run_task(_cfg(f"eval.intervals_file={f}", "eval.interval_range_power=1.0"), tmp_path / "r", Log())
