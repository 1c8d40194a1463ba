"""Baselines never return an impossible depth: where a smoother undershoots beyond a near-far edge
(robust DCT smoothing reached -8 m here, CP completion clamped to 0) the nearest return's depth is
given instead, checked against a brute-force nearest search; elsewhere the output is unchanged."""

import importlib

import pytest
import torch

from fusionnet.densify import CPDensifier, DCTDensifier
from fusionnet.densify.nearest import positive_or_nearest


def _near_far_edge():
    torch.manual_seed(0)
    grey = torch.rand(1, 1, 64, 96)
    sparse = torch.zeros(1, 1, 64, 96)
    sparse[0, 0, 30:34:2, 10:90:3] = 60.0  # a far wall just above a near object: smoothers ring
    sparse[0, 0, 36:40:2, 10:90:3] = 1.0
    sparse[0, 0, 10, 5:90:7] = 0.5
    return grey, sparse


def _brute_nearest(sparse: torch.Tensor, r: int, c: int) -> torch.Tensor:
    ys, xs = torch.nonzero(sparse[0, 0] > 0, as_tuple=True)
    d2 = (ys - r) ** 2 + (xs - c) ** 2
    ties = d2 == d2.min()
    return sparse[0, 0, ys[ties], xs[ties]]  # any of the equidistant returns is a nearest one


@pytest.mark.parametrize("make", [DCTDensifier, CPDensifier], ids=["dct", "cp"])
def test_no_depth_at_or_below_zero_and_the_rest_unchanged(make, monkeypatch):
    grey, sparse = _near_far_edge()
    out, _ = make()(grey, sparse)
    assert bool((out > 0).all()), f"min {float(out.min())}"
    with monkeypatch.context() as m:  # the same module without the fallback: what it returned before
        m.setattr(importlib.import_module(make.__module__), "positive_or_nearest", lambda o, s: o)
        before, _ = make()(grey, sparse)
    bad = before <= 0
    assert int(bad.sum()) > 100  # the case does undershoot without the fallback
    assert torch.equal(out[~bad], before[~bad])
    for r, c in torch.nonzero(bad[0, 0])[::97].tolist():
        assert float(out[0, 0, r, c]) in _brute_nearest(sparse, r, c).tolist()


def test_frames_without_returns_stay_zero_and_clean_outputs_are_the_same_tensor():
    out = torch.tensor([[[[2.0, 3.0]]], [[[0.0, 0.0]]]])
    sparse = torch.tensor([[[[2.0, 0.0]]], [[[0.0, 0.0]]]])
    got = positive_or_nearest(out, sparse)
    assert got is out and got[1].eq(0).all()


def test_a_diverged_cp_fit_takes_the_nearest_return_not_nan(monkeypatch):
    """L-BFGS can diverge (126,425 of 131,072 pixels NaN on one frame of development rendering 5):
    the reconstruction's non-finite pixels take the nearest return, the returns stay as they are."""
    import fusionnet.densify.cp_completion as cp

    grey, sparse = _near_far_edge()
    real = cp.cp_wopt

    def diverged(*args, **kwargs):
        f = real(*args, **kwargs)
        f[0][5:40] = float("nan")  # rows 5-39 of the reconstruction become NaN
        return f

    monkeypatch.setattr(cp, "cp_wopt", diverged)
    out, _ = CPDensifier(iters=5)(grey, sparse)
    assert bool(torch.isfinite(out).all()) and bool((out > 0).all())
    obs = sparse > 0
    assert torch.equal(out[obs], sparse[obs])
    for r, c in ((6, 0), (20, 50), (39, 95)):  # inside the diverged rows, off the returns
        assert float(out[0, 0, r, c]) in _brute_nearest(sparse, r, c).tolist()
