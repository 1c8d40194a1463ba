"""The GP's global prior mean (``mean=FillMean(prior)``) and log-depth mode."""

import pytest
import torch
from torch import nn

from fusionnet.densify import (
    ConstantMean,
    FillMean,
    GaussianLikelihood,
    GPDensifier,
    GuidedDensifier,
    SpatialGreyKernel,
    VarianceFactors,
    ZeroMean,
)


class ConstantFill(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.c = c

    def forward(self, grey, sparse):
        return torch.full_like(sparse, self.c), None


def _scene(seed=0, H=48, W=64, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    grey = torch.rand(1, 1, H, W, generator=g, dtype=dtype)
    depth = 4.0 + 3.0 * torch.linspace(0, 1, W, dtype=dtype).expand(1, 1, H, W) + 0.3 * grey
    sparse = torch.zeros_like(depth)
    sparse[..., ::5, ::2] = depth[..., ::5, ::2]
    return grey, sparse, depth


def _gp(**kw):
    return GPDensifier(
        SpatialGreyKernel(30.0, 0.05, 2.0), likelihood=GaussianLikelihood(0.05), context=8, **kw
    ).double()


def test_residual_gp_with_a_constant_fill_equals_the_plain_gp():
    grey, sparse, _ = _scene()
    c = 2.5
    # (the clamps differ by design: a fill mean is clamped to the frame's range, the others to the window's)
    fill = _gp(mean=FillMean(ConstantFill(c)), clamp_to_window=False)(grey, sparse)
    shifted = torch.where(sparse > 0, sparse - c, sparse)
    plain = _gp(mean=ZeroMean(), clamp_to_window=False)(grey, shifted)
    assert torch.allclose(fill[0], plain[0] + c, atol=1e-9) and torch.allclose(fill[1], plain[1], atol=1e-9)


def test_log_depth_mean_and_variance_against_monte_carlo():
    grey, sparse, _ = _scene(1)
    log_gp = _gp(mean=ZeroMean(), log_depth="mean")
    depth, var = log_gp(grey, sparse)
    # the same GP on log-depth values, in linear mode, gives the latent mean and variance
    lin = _gp(mean=ZeroMean())
    logs = torch.where(sparse > 0, sparse.log(), sparse)
    mu, s = lin(grey, logs)
    s = s + lin.noise_var
    g = torch.Generator().manual_seed(0)
    near = torch.nonzero(s.reshape(-1) < 0.05).squeeze(1)  # near data (a heavy-tailed prior converges slowly)
    idx = near[torch.randint(0, near.numel(), (40,), generator=g)]
    z = torch.randn(40, 200_000, generator=g, dtype=torch.float64)
    y = torch.exp(mu.reshape(-1)[idx, None] + s.reshape(-1)[idx, None].sqrt() * z)
    assert torch.allclose(depth.reshape(-1)[idx], y.mean(1), rtol=2e-3)
    assert torch.allclose(var.reshape(-1)[idx], y.var(1), rtol=3e-2)
    assert log_gp.predictive_noise_var == 0.0


def test_log_depth_is_positive_and_the_fill_removes_seams():
    grey, sparse, depth = _scene(2, 64, 96)
    spike = sparse.clone()
    spike[..., 30, 50] = 0.3  # one near return next to far ones: a linear GP overshoots below zero
    d_log, _ = _gp(mean=ConstantMean(), log_depth=True)(grey, spike)
    assert (d_log > 0).all()
    sparse[..., :, 40:] = 0  # a wide hole: far from data
    fill, _ = GuidedDensifier(31, 1e-2)(grey, sparse)
    d_fill, v_fill = _gp(mean=FillMean(GuidedDensifier(31, 1e-2)), log_depth=True)(grey, sparse)
    d_const, _ = _gp(mean=ConstantMean(), log_depth=True)(grey, sparse)
    assert (d_fill > 0).all() and torch.isfinite(v_fill).all()

    assert torch.allclose(d_fill[..., 48:], fill[..., 48:], rtol=1e-9)
    # the paper's window-mean prior instead repeats the mean of the nearest window with data
    assert not torch.allclose(d_const[..., 48:], fill[..., 48:], rtol=1e-3)


def test_bad_options():
    with pytest.raises(TypeError, match="mean must be a PriorMean"):
        GPDensifier(mean="fill")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="FillMean needs a densifier"):
        FillMean(3.0)
    with pytest.raises(ValueError, match="^scale must be"):
        VarianceFactors(scale=0.0)
    with pytest.raises(TypeError, match="likelihood must be a GaussianLikelihood"):
        GPDensifier(likelihood=0.05)
    with pytest.raises(TypeError, match="variance_factors must be a VarianceFactors"):
        GPDensifier(variance_factors={"scale": 2.0})
    with pytest.raises(TypeError, match="^GPDensifier's calibration is variance_factors now$"):
        GPDensifier(calibration=VarianceFactors())  # the 0.3 pre-releases' name


def test_log_depth_names_its_estimate_and_the_old_key_is_refused():
    """``log_depth`` is false, true (= "median") or "mean"; ``log_estimate`` (merged into it) is
    refused in one line that names the new key."""
    g = _gp(mean=ZeroMean(), log_depth="median")
    assert (g.log_depth, g.log_estimate) == (True, "median")
    assert (_gp(log_depth=True).log_estimate, _gp(log_depth="mean").log_estimate) == ("median", "mean")
    assert _gp(log_depth=False).log_depth is False
    for bad in (0, 1, "log", None):
        with pytest.raises(ValueError, match="log_depth must be false, true"):
            _gp(log_depth=bad)
    with pytest.raises(TypeError, match=r"log_estimate is log_depth \('median' or 'mean'\) now"):
        GPDensifier(log_depth=True, log_estimate="mean")
