"""``fusionnet-fit --objective ml2``'s variance factor: the quantile fit of the hold-out objective,
applied on top of the base config's spread term (which the written YAML inherits), reaches the
nominal ±1σ coverage on the inner split, computed here from the GP's own output."""

import torch

from fusionnet.cli.fit_gp import calibrate, yaml_lines
from fusionnet.densify import GaussianLikelihood, GPDensifier, SpatialGreyKernel, VarianceCalibration


def _splits():
    g = torch.Generator().manual_seed(0)
    out = []
    for _ in range(2):
        grey = torch.rand(1, 1, 48, 64, generator=g)
        depth = 5 + 3 * torch.rand(48, 64, generator=g)
        depth[:, 32:] += 10  # a depth edge: the spread term matters there
        sa, tb = torch.zeros(48, 64), torch.zeros(48, 64)
        sa[::4, ::2], tb[2::4, 1::2] = depth[::4, ::2], depth[2::4, 1::2]
        out.append((grey, sa, tb))
    return out


def test_the_factor_keeps_the_base_spread_and_reaches_the_nominal_coverage():
    gp = GPDensifier(SpatialGreyKernel(16.0, 0.05, 4.0), likelihood=GaussianLikelihood(0.3),
                     calibration=VarianceCalibration(7.0, spread=1.0, prior_scale=3.0))  # fmt: skip
    splits = _splits()
    scale, before, after = calibrate(gp, splits)
    assert gp.calibration.spread == 1.0 and gp.calibration.prior_scale is None and gp.calibration.scale == scale
    inside = total = 0
    with torch.no_grad():
        for grey, sa, tb in splits:
            d, v = gp(grey, sa[None, None])
            m = tb[None, None] > 0
            sd = (v + gp.predictive_noise_var)[m].sqrt()
            inside += int(((d[m] - tb[None, None][m]).abs() <= sd).sum())
            total += int(m.sum())
    assert abs(inside / total - 0.6827) < 0.01 and after == inside / total
    assert abs(before - 0.6827) > 0.02  # the base's factor was off: the fit had something to do


def test_yaml_lines_nest_dotted_settings_and_write_null():
    lines = yaml_lines({"kernel.k_p": 16.0, "likelihood.noise_std": 0.3, "calibration.scale": 2.5,
                        "calibration.prior_scale": None, "context": 24})  # fmt: skip
    assert lines == ["kernel:", "  k_p: 16", "likelihood:", "  noise_std: 0.3", "calibration:", "  scale: 2.5",
                     "  prior_scale: null", "context: 24"]  # fmt: skip
