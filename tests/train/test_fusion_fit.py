"""The fusion fit's two operating points: the calibrated fit equals scikit-learn's logistic
regression, and the safe one is the most accurate of the (hazard weight, decision shift) candidates
that keep the training false-free share within the budget (checked by brute force in numpy)."""

import numpy as np
import torch
from sklearn.linear_model import LogisticRegression

from fusionnet.fsd.fusion_model import TERMS, ZONES
from fusionnet.train.fusion import SHIFTS, _fit_models


def _data(n=6000, seed=0):
    """Design rows in the fusion's layout (zone blocks of TERMS), a free label and hazard pixels that
    the sources find hard to tell from floor."""
    g = torch.Generator().manual_seed(seed)
    t = len(TERMS)
    x = torch.zeros(n, len(ZONES) * t, dtype=torch.float64)
    zone = torch.randint(len(ZONES), (n,), generator=g)
    feats = torch.randn(n, t - 1, generator=g, dtype=torch.float64)
    y = (feats[:, 0] + 0.8 * feats[:, 1] + 0.5 * torch.randn(n, generator=g, dtype=torch.float64) > -1.0).double()
    haz = (y == 0) & (torch.rand(n, generator=g) < 0.5)
    feats[haz, 0] += 0.8  # hazards look more like floor than other obstacles do
    for k in range(len(ZONES)):
        on = zone == k
        x[on, k * t] = 1.0
        x[on, k * t + 1 : (k + 1) * t] = feats[on]
    return x.float(), y, haz


def test_calibrated_fit_matches_scikit_learn():
    x, y, haz = _data()
    got = _fit_models(x, y, haz, (1.0,), 0.05)["calibrated"]
    ref = LogisticRegression(C=1e6, fit_intercept=False, max_iter=5000, tol=1e-10).fit(x.numpy(), y.numpy())
    p_got = torch.sigmoid(x.double() @ got.weights.reshape(-1)).numpy()
    p_ref = ref.predict_proba(x.numpy())[:, 1]
    assert np.abs(p_got - p_ref).max() < 0.02


def test_safe_point_is_the_most_accurate_candidate_within_the_budget():
    x, y, haz = _data(seed=1)
    lams, budget = (1.0, 3.0, 10.0), 0.05
    models = _fit_models(x, y, haz, lams, budget)
    safe = models["safe"]
    free = (x.double() @ safe.weights.reshape(-1) > 0).numpy()
    truth, h = (y > 0.5).numpy(), haz.numpy()
    ff, acc = free[h].mean(), (free == truth).mean()
    assert ff <= budget and abs(ff - safe.info["train_false_free"]) < 1e-12
    assert abs(acc - safe.info["train_accuracy"]) < 1e-12
    # brute force over the same candidates: each weight's fit, each shift of every zone's bias
    best = -1.0
    assert len(safe.info["tried"]) == len(lams) * len(SHIFTS)
    for lam, shift, c_ff, c_acc in safe.info["tried"]:
        assert any(abs(shift - s) < 1e-4 for s in SHIFTS) and lam in lams
        if c_ff <= budget:
            best = max(best, c_acc)
    assert abs(acc - best) < 1e-5
    # the old rule (threshold 0.5, the smallest weight within the budget) is among the candidates,
    # so the chosen point is at least as accurate
    at_half = [c for c in safe.info["tried"] if abs(c[1]) < 1e-9 and c[2] <= budget]
    assert all(acc >= c[3] - 1e-5 for c in at_half)
    # the calibrated row calls more hazard pixels free than the budget allows on this data
    cal = (x.double() @ models["calibrated"].weights.reshape(-1) > 0).numpy()
    assert cal[h].mean() > budget


def test_an_impossible_budget_gives_the_most_cautious_candidate():
    x, y, haz = _data(seed=2)
    safe = _fit_models(x, y, haz, (1.0, 3.0), 0.0)["safe"]
    lowest = min(c[2] for c in safe.info["tried"])
    assert abs(safe.info["train_false_free"] - lowest) < 1e-5


def test_scored_like_the_evaluation_counts_weights_and_off_floor_pixels():
    """Rows standing for several pixels and pixels without a row (off the floor: called not free)
    enter the candidates' scores as the evaluation counts a frame's pixels."""
    x, y, haz = _data(seed=3)
    w = torch.where(torch.arange(len(y)) % 2 == 0, 3.0, 1.0).double()
    rest = torch.tensor([5000.0, 4000.0, 800.0], dtype=torch.float64)  # off floor: all, not free, hazard
    safe = _fit_models(x, y, haz, (1.0, 3.0), 0.05, (w, rest))["safe"]
    free = (x.double() @ safe.weights.reshape(-1) > 0).numpy()
    wn, truth, h = w.numpy(), (y > 0.5).numpy(), haz.numpy()
    ff = wn[free & h].sum() / (wn[h].sum() + 800.0)
    acc = (wn[free == truth].sum() + 4000.0) / (wn.sum() + 5000.0)
    assert abs(ff - safe.info["train_false_free"]) < 1e-9 and abs(acc - safe.info["train_accuracy"]) < 1e-9
    assert ff <= 0.05
