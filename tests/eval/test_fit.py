"""The GP fit of ``fusionnet-fit`` (:mod:`fusionnet.eval.holdout.fit`): its settings checked once, the
written config nested by OmegaConf, and the ml2 objective's intervals reaching the nominal coverage on
the inner split through the one interval calibration (the base's spread kept)."""

import pytest
import torch
from omegaconf import OmegaConf

from fusionnet.data.holdout import KeepEvery, LeaveOneOut
from fusionnet.densify import GaussianLikelihood, GPDensifier, SpatialGreyKernel, VarianceFactors
from fusionnet.eval.holdout.fit import FitSettings, FittedConfig, _calibrated
from fusionnet.eval.holdout.inner import InnerSplit, score_splits

TWO_SETTINGS = ["grid.mean.prior.s=[300]", "grid.kernel.k_p_rows=[100]", "grid.kernel.k_p=[16,64]",
                "grid.kernel.k_i=[0.01]", "grid.kernel.outputscale=[0.25]",
                "grid.likelihood.noise_std=[0.3]"]  # fmt: skip


def _splits():
    g = torch.Generator().manual_seed(0)
    out = []
    for i in range(2):
        grey = torch.rand(48, 64, generator=g)
        depth = 5 + 3 * torch.rand(48, 64, generator=g)
        depth[:, 32:] += 10  # a depth edge: the spread term matters there
        sa, tb = torch.zeros(48, 64), torch.zeros(48, 64)
        sa[::4, ::2], tb[2::4, 1::2] = depth[::4, ::2], depth[2::4, 1::2]
        out.append(InnerSplit(f"s{i}", grey, sa, tb))
    return out


def test_ml2_calibration_keeps_the_base_spread_and_reaches_the_nominal_coverage():
    gp = GPDensifier(SpatialGreyKernel(16.0, 0.05, 4.0), likelihood=GaussianLikelihood(0.3),
                     variance_factors=VarianceFactors(7.0, spread=1.0, prior_scale=3.0))  # fmt: skip
    splits = _splits()
    before = score_splits(gp, splits)["z"]
    settings, _ = _calibrated(gp, splits, spreads=(float(gp.variance_factors.spread),))
    assert settings["variance_factors.spread"] == 1.0 == gp.variance_factors.spread
    assert settings["variance_factors.scale"] == gp.variance_factors.scale
    z = score_splits(gp, splits)["z"]
    inside = float((z.abs() <= 1).double().mean())  # the standardised errors after, computed again
    assert abs(inside - 0.6827) < 0.01
    assert abs(float((before.abs() <= 1).double().mean()) - 0.6827) > 0.02  # the base was off: work to do


def test_the_written_config_nests_dotted_settings_writes_null_and_inherits_the_base():
    fitted = FittedConfig(
        "gp_robust",
        {
            "kernel.k_p": 16.0,
            "likelihood.noise_std": 0.3,
            "variance_factors.scale": 2.5,
            "variance_factors.prior_scale": None,
            "context": 24,
            "kernel.k_i": 0.0123456789,
        },  # fmt: skip
        ["Fitted by: fusionnet-fit data=x", "second line"],
        {},
    )
    text = fitted.yaml()
    assert text.startswith("# Fitted by: fusionnet-fit data=x\n# second line\n")
    cfg = OmegaConf.create(text)
    assert list(cfg.defaults) == ["gp_robust", "_self_"]
    assert cfg.kernel == {"k_p": 16, "k_i": 0.0123457} and cfg.likelihood.noise_std == 0.3
    assert cfg.variance_factors.scale == 2.5 and cfg.variance_factors.prior_scale is None and cfg.context == 24


def test_settings_are_checked_once_and_the_nested_grid_is_flattened():
    s = FitSettings.from_mapping({"objective": "holdout", "iters": 5, "factor": 2, "inner": "auto",
                                  "grid": {"kernel": {"k_p": [16, 64]}, "context": 8}})  # fmt: skip
    assert s.grid == (("kernel.k_p", (16.0, 64.0)), ("context", (8.0,)))
    assert hash(s) == hash(FitSettings("holdout", 5, 2, "auto", s.grid))
    assert s.inner_kind(LeaveOneOut()) == "leave_one_out" and s.inner_kind(KeepEvery(4)) == "scale_matched"
    with pytest.raises(ValueError, match="objective must be one of ml2, holdout"):
        FitSettings(objective="ml3")
    with pytest.raises(ValueError, match="inner must be one of"):
        FitSettings(inner="random")
    with pytest.raises(ValueError, match="factor must be an integer >= 1"):
        FitSettings(factor=0)
    with pytest.raises(ValueError, match="grid.kernel.k_p: values must be"):
        FitSettings(grid=(("kernel.k_p", ("big",)),))


def test_a_ringless_lidar_is_fitted_on_its_elevation_bands(tmp_path):
    """``fusionnet-fit`` on a LiDAR without rings: the evaluation's ``data.holdout=auto`` falls back
    to elevation bands and so does the fit (it refused with "the points do not form rings" before);
    ``blocks`` is refused in one line."""
    import os
    import subprocess
    import sys

    from tests.eval.test_holdout_protocols import ringless_sequence

    seq = ringless_sequence(tmp_path / "dgp_like")
    out = tmp_path / "gp_ringless.yaml"
    fit = os.path.join(os.path.dirname(sys.executable), "fusionnet-fit")
    common = ["data=sequence", f"data.path={seq}", f"hydra.run.dir={tmp_path / 'h'}", "threads=1"]
    res = subprocess.run([fit, *common, *TWO_SETTINGS, f"out={out}"], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    cfg = OmegaConf.load(out)
    assert cfg.kernel.k_p in (16, 64) and cfg.variance_factors.scale > 0
    assert "elevation bands" in out.read_text().split("defaults:")[0]
    report = OmegaConf.load(out.with_suffix(".json"))
    assert report.holdout == "elevation_bands" and len(report.grid_rows) == 2
    res = subprocess.run([fit, *common, "data.holdout=blocks", f"out={out}"], capture_output=True, text=True,
                         timeout=600)  # fmt: skip
    assert res.returncode == 2 and res.stderr.strip().startswith("fusionnet-fit: error: data.holdout=blocks")


def test_leave_one_frame_out_picks_on_the_other_frames():
    """Three splits, two settings: setting a is best pooled, but on the two others than split 2 b is
    best, so split 2's left-out choice is b; checked against the pooled RMSEs written out by hand."""
    from fusionnet.eval.holdout.fit import leave_one_frame_out

    def split(name, n):
        t = torch.zeros(4, 4)
        t.view(-1)[:n] = 1.0
        return InnerSplit(name, torch.zeros(4, 4), torch.zeros(4, 4), t)

    splits = [split("f0", 4), split("f1", 4), split("f2", 8)]
    rows = [{"s": "a", "rmse": 1.0, "per_split": [1.3, 1.3, 0.5]},
            {"s": "b", "rmse": 1.1, "per_split": [1.0, 1.0, 1.2]}]  # fmt: skip
    out = leave_one_frame_out(rows, splits)
    # without f2: a 1.3, b 1.0 -> b; without f0: a sqrt((1.69*4 + 0.25*8) / 12) = 0.85, b 1.13 -> a
    assert [o["chosen_on_others"]["s"] for o in out] == ["a", "a", "b"]
    assert out[2]["rmse_chosen_on_others"] == 1.2 and out[2]["rmse_chosen_on_all"] == 0.5


def test_the_scored_objective_fits_on_the_scored_rings_and_reports_leave_one_frame_out(tmp_path):
    import os
    import subprocess
    import sys

    from tests.eval.test_holdout_protocols import ringless_sequence

    seq = ringless_sequence(tmp_path / "dgp_like", frames=3)
    out = tmp_path / "gp_scored.yaml"
    fit = os.path.join(os.path.dirname(sys.executable), "fusionnet-fit")
    args = ["data=sequence", f"data.path={seq}", f"hydra.run.dir={tmp_path / 'h'}", "threads=1", "objective=scored"]
    res = subprocess.run([fit, *args, *TWO_SETTINGS, f"out={out}"], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    report = OmegaConf.load(out.with_suffix(".json"))
    assert report.objective == "scored" and len(report.leave_one_frame_out) == 3
    assert all(r.rmse_chosen_on_others >= 0 for r in report.leave_one_frame_out)
    assert "Leave one frame out" in out.read_text() and OmegaConf.load(out).kernel.k_p in (16, 64)
    tied = [a for a in TWO_SETTINGS if "k_p=" not in a] + ["grid.kernel.k_p=[16,16]"]  # two equal rows: a tie
    res = subprocess.run([fit, *args, *tied, f"out={out}"], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "warning: 2 settings tie at the best RMSE" in res.stderr and "the same values" in res.stderr
