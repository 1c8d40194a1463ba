"""Student-t predictive intervals: against scipy.stats, recovery of a known t, and the
leave-one-unit-out fit that never reads the unit it calibrates."""

import math

import pytest
import torch
from scipy import stats

from fusionnet.metrics.depth import coverage, gaussian_nll
from fusionnet.metrics.intervals import (
    LEVEL1,
    LEVEL2,
    StudentTIntervals,
    leave_one_frame_out,
    leave_one_out_intervals,
)


def _t_sample(n, dof, scale, seed=0):
    return torch.from_numpy(stats.t.rvs(dof, scale=scale, size=n, random_state=seed))


@pytest.mark.parametrize("dof", [1.0, 1.6, 4.0, 30.0])
def test_half_width_and_nll_match_scipy(dof):
    t = StudentTIntervals(scale=0.7, dof=dof)
    for level in (LEVEL1, LEVEL2, 0.5):
        lo, hi = stats.t.interval(level, dof, scale=0.7)
        assert t.half_width(level) == pytest.approx(hi, rel=1e-9) and lo == pytest.approx(-hi)
    e = torch.linspace(-5, 5, 101, dtype=torch.float64)
    var = torch.full_like(e, 2.0)  # sd sqrt(2): the t's scale is 0.7 sqrt(2)
    ref = -stats.t.logpdf(e.numpy(), dof, scale=0.7 * math.sqrt(2)).mean()
    assert t.nll(e, var) == pytest.approx(ref, rel=1e-10)


def test_gaussian_case_is_the_plain_metrics():
    g = torch.Generator().manual_seed(1)
    err = torch.randn(500, generator=g, dtype=torch.float64)
    var = torch.rand(500, generator=g, dtype=torch.float64) + 0.2
    t = StudentTIntervals()  # scale 1, dof inf
    mean = torch.full_like(err, 10.0)  # targets must be positive depths there
    assert t.coverage(err, var, LEVEL1) == pytest.approx(coverage(mean, var, mean + err, 1.0), abs=1e-12)
    assert t.coverage(err, var, LEVEL2) == pytest.approx(coverage(mean, var, mean + err, 2.0), abs=1e-12)
    assert t.nll(err, var) == pytest.approx(gaussian_nll(mean, var, mean + err), rel=1e-9)


@pytest.mark.parametrize("dof,scale", [(1.5, 0.02), (3.0, 0.4), (8.0, 2.0)])
def test_fit_recovers_a_known_t(dof, scale):
    z = _t_sample(200_000, dof, scale)
    t = StudentTIntervals.fit(z)
    assert t.dof == pytest.approx(dof, rel=0.1)
    assert t.scale == pytest.approx(scale, rel=0.03)


def test_fit_holds_both_levels_in_sample_for_any_tail():
    g = torch.Generator().manual_seed(2)
    for z in (torch.randn(5000, generator=g) ** 3, torch.rand(5000, generator=g) - 0.5, _t_sample(5000, 1.2, 3.0)):
        t = StudentTIntervals.fit(z)
        one = torch.ones_like(z)
        c1, c2 = t.coverage(z, one, LEVEL1), t.coverage(z, one, LEVEL2)
        assert c1 == pytest.approx(LEVEL1, abs=2e-3)
        if math.isinf(t.dof):  # lighter tails than a Gaussian (the uniform): 95.45 % is over-covered
            assert c2 >= LEVEL2
        else:
            assert c2 == pytest.approx(LEVEL2, abs=2e-3)


def test_gaussian_errors_give_a_gaussian_or_a_large_dof():
    z = torch.randn(100_000, generator=torch.Generator().manual_seed(3), dtype=torch.float64) * 3.0
    t = StudentTIntervals.fit(z)
    assert t.dof > 15 and t.scale == pytest.approx(3.0, rel=0.03)


def test_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="scale"):
        StudentTIntervals(scale=0.0)
    with pytest.raises(ValueError, match="scale"):
        StudentTIntervals(scale=math.nan)
    with pytest.raises(ValueError, match="dof"):
        StudentTIntervals(dof=0.05)
    with pytest.raises(ValueError, match="at least"):
        StudentTIntervals.fit(torch.tensor([1.0, math.nan, math.inf] * 5))
    with pytest.raises(ValueError, match="quantile is 0"):
        StudentTIntervals.fit(torch.zeros(100))
    with pytest.raises(ValueError, match="level"):
        StudentTIntervals().half_width(1.0)
    with pytest.raises(ValueError, match="2 units"):
        leave_one_out_intervals(torch.ones(50), torch.zeros(50, dtype=torch.long))
    with pytest.raises(ValueError, match="shapes"):
        leave_one_out_intervals(torch.ones(50), torch.zeros(49, dtype=torch.long))
    with pytest.raises(ValueError, match="2 frames"):
        leave_one_frame_out([torch.ones(50)])


def test_a_unit_never_reaches_its_own_intervals():
    zs = [_t_sample(3000, 2.0, s, seed=k) for k, s in enumerate((0.5, 1.0, 2.0))]
    base = leave_one_frame_out(zs)
    changed = list(zs)
    changed[1] = zs[1] * 50.0  # frame 1's errors much larger: only the others' intervals move
    moved = leave_one_frame_out(changed)
    assert moved[1] == base[1]
    assert moved[0].scale > 2 * base[0].scale and moved[2].scale > 2 * base[2].scale
    # the same through unit labels (e.g. image sectors)
    z, lab = torch.cat(zs), torch.cat([torch.full((3000,), k) for k in range(3)])
    fits = leave_one_out_intervals(z, lab)
    assert [fits[k] for k in range(3)] == base
    assert fits[0] == StudentTIntervals.fit(torch.cat(zs[1:]))


def test_save_load_round_trip_and_bad_files(tmp_path):
    from fusionnet.metrics.intervals import load_intervals, save_intervals

    fits = {"gp": StudentTIntervals(0.3, 1.7), "g": StudentTIntervals(2.0, math.inf)}
    p = save_intervals(tmp_path / "a" / "intervals.json", fits, dataset="x")
    assert load_intervals(p) == fits
    lo, hi = fits["gp"].interval(torch.tensor([10.0]), torch.tensor([4.0]), LEVEL2)
    assert float(hi - 10) == pytest.approx(0.3 * 2 * stats.t.ppf(0.5 + LEVEL2 / 2, 1.7), rel=1e-6)
    assert float(10 - lo) == pytest.approx(float(hi - 10))
    with pytest.raises(FileNotFoundError):
        load_intervals(tmp_path / "none.json")
    bad = tmp_path / "bad.json"
    cases = {
        "{not json": "not JSON",
        '{"intervals": {}}': "no 'intervals'",
        '{"intervals": {"gp": {"scale": 1.0}}}': "dof",
        '{"intervals": {"gp": {"scale": -1.0, "dof": 3}}}': "scale",
    }
    for text, message in cases.items():
        bad.write_text(text)
        with pytest.raises(ValueError, match=message):
            load_intervals(bad)


def test_reference_round_trip_and_a_missing_reference_is_a_clear_error(tmp_path):
    from fusionnet.eval.holdout.intervals import Scored, fit_all, with_fixed_rows
    from fusionnet.metrics.intervals import load_intervals, save_intervals

    with pytest.raises(ValueError, match="reference"):
        StudentTIntervals(1.0, 3.0, "bogus")
    t = StudentTIntervals(0.5, 2.0, "inner_q68")
    assert load_intervals(save_intervals(tmp_path / "i.json", {"gp": t})) == {"gp": t}
    r = StudentTIntervals(0.5, 2.0, "none", 1.0)
    assert load_intervals(save_intervals(tmp_path / "r.json", {"gp": r})) == {"gp": r}
    with pytest.raises(ValueError, match="range_power"):
        StudentTIntervals(1.0, 3.0, "none", -1.0)
    e = _t_sample(400, 2.0, 1.0)
    v = torch.ones_like(e)
    row = {"method": "depth:gp", "n_points": 400}
    sec = torch.zeros(400, dtype=torch.long)
    with pytest.raises(ValueError, match="reference scale"):
        with_fixed_rows([row], {"depth:gp": [Scored(row, e, v, sec, None)]}, {"gp": t})
    # with a reference r the errors count in units of r * sd: the same as dividing them by r
    out = with_fixed_rows([row], {"depth:gp": [Scored(row, e, v, sec, 2.0)]}, {"gp": t})
    assert out[1]["cov1"] == StudentTIntervals(0.5, 2.0).metrics(e / 2.0, v)["cov1"]
    # fit_all divides by the references when every frame has one, and says so
    runs = [Scored(row, e, v, sec, 2.0), Scored(row, 3 * e, v, sec, 6.0)]
    assert fit_all({"depth:gp": runs})["gp"] == StudentTIntervals.fit(torch.cat([e / 2, e / 2]), "inner_q68")
    assert fit_all({"depth:gp": [runs[0], Scored(row, e, v, sec, None)]})["gp"].reference == "none"


def test_range_scaled_sd():
    from fusionnet.eval.holdout.inner import range_scaled_sd

    d = torch.tensor([0.2, 1.0, 4.0, 50.0], dtype=torch.float64)
    v = torch.tensor([4.0, 4.0, 1.0, 0.25], dtype=torch.float64)
    assert torch.equal(range_scaled_sd(d, v, 0.0), v.sqrt())
    assert torch.allclose(range_scaled_sd(d, v, 1.0), torch.tensor([2.0, 2.0, 4.0, 25.0], dtype=torch.float64))
    assert torch.allclose(range_scaled_sd(d, v, 0.5), v.sqrt() * d.clamp_min(1) ** 0.5)


def test_frame_calibration_by_blocks_of_consecutive_frames():
    """With ``block=2`` a frame's intervals come from the frames outside its pair: two near-duplicate
    frames with large errors no longer calibrate each other."""
    from fusionnet.eval.holdout.intervals import Scored, with_calibrated_rows

    g = torch.Generator().manual_seed(0)
    runs, rows = [], []
    for k, scale in enumerate((1.0, 1.0, 3.0, 3.0)):  # frames 2 and 3: a harder stretch of the drive
        row = {"frame": f"f{k}", "method": "depth:gp"}
        e = scale * torch.randn(400, generator=g, dtype=torch.float64)
        runs.append(Scored(row, e, torch.ones(400, dtype=torch.float64), torch.zeros(400, dtype=torch.long)))
        rows.append(row)
    one = {
        r["frame"]: r
        for r in with_calibrated_rows(rows, {"depth:gp": runs}, "frame", 8)
        if r["method"].endswith(":xcal")
    }
    two = {r["frame"]: r for r in with_calibrated_rows(rows, {"depth:gp": runs}, "frame", 8, block=2)
           if r["method"].endswith(":xcal")}  # fmt: skip
    # leave-one-out: frame 3's intervals include frame 2's errors (scale 3); by pairs they do not
    assert two["f3"]["interval_scale"] < one["f3"]["interval_scale"]
    assert two["f3"]["cov2"] < one["f3"]["cov2"]  # the honest (out-of-block) coverage is lower
    assert two["f0"]["interval_scale"] == two["f1"]["interval_scale"]  # one fit per block
    with pytest.raises(ValueError, match="interval_block must be an integer >= 1"):
        with_calibrated_rows(rows, {"depth:gp": runs}, "frame", 8, block=0)
