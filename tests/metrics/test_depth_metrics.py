"""AUSE / sparsification against a plain numpy reference, including tied uncertainties."""

import math

import numpy as np
import pytest
import torch

from fusionnet.metrics import sparsification_curve
from fusionnet.metrics.depth import ause


def _reference_curve(err, unc, steps, perms=0, seed=0):
    """Remove the ceil-free fraction k = floor(i / steps * n) most uncertain pixels (numpy); with ties,
    average the remaining mean squared error over ``perms`` random orders of the tied pixels."""
    err, unc = np.asarray(err, float), np.asarray(unc, float)
    n = err.size
    ks = np.minimum((np.arange(steps) / steps * n).astype(int), n - 1)
    rng = np.random.default_rng(seed)
    mses = []
    for _ in range(max(perms, 1)):
        tie_break = rng.random(n) if perms else np.zeros(n)
        order = np.lexsort((tie_break, -unc))  # most uncertain first, ties in random order
        e2 = err[order] ** 2
        mses.append([e2[k:].mean() for k in ks])
    return np.sqrt(np.mean(mses, axis=0))


def test_curve_matches_reference_without_ties():
    g = torch.Generator().manual_seed(0)
    err = torch.rand(997, generator=g, dtype=torch.float64) * 3
    unc = torch.rand(997, generator=g, dtype=torch.float64)
    ours = sparsification_curve(err, unc, 50).numpy()
    np.testing.assert_allclose(ours, _reference_curve(err, unc, 50), rtol=1e-12)


def test_tied_uncertainties_count_as_the_expectation_over_their_orders():
    g = torch.Generator().manual_seed(1)
    err = torch.rand(400, generator=g, dtype=torch.float64) * 2
    unc = torch.randint(0, 4, (400,), generator=g).double()  # 4 tie groups
    ours = sparsification_curve(err, unc, 40).numpy()
    ref = _reference_curve(err, unc, 40, perms=3000)
    np.testing.assert_allclose(ours, ref, rtol=5e-3)


def test_ause_does_not_depend_on_the_order_of_ties():
    g = torch.Generator().manual_seed(2)
    target = 5 + torch.rand(2000, generator=g, dtype=torch.float64)
    mean = target + torch.randn(2000, generator=g, dtype=torch.float64)
    var = torch.where(torch.rand(2000, generator=g) < 0.5, 1.0, 0.25).double()  # two constant regions
    values = set()
    for seed in range(5):
        p = torch.randperm(2000, generator=torch.Generator().manual_seed(seed))
        values.add(round(ause(mean[p], var[p], target[p]), 12))
    assert len(values) == 1
    # one uniform variance: removing any fraction keeps the overall RMSE; the area is the oracle's gap
    flat = ause(mean, torch.ones_like(mean), target)
    rmse = float(((mean - target) ** 2).mean().sqrt())
    oracle = sparsification_curve((mean - target).abs(), (mean - target).abs(), 100)
    assert math.isclose(flat, float((rmse - oracle).mean()), rel_tol=1e-9)


def test_ause_of_a_perfect_ranking_is_zero_and_empty_input_is_nan():
    err = torch.linspace(0, 1, 101, dtype=torch.float64)
    target = torch.full((101,), 10.0, dtype=torch.float64)  # depth targets are positive
    assert ause(target + err, err**2, target) == pytest.approx(0.0, abs=1e-12)
    assert math.isnan(ause(target[:1] + err[:1], err[:1], target[:1]))
