"""Depth and uncertainty metrics on pixels with ground truth (SPEC §4)."""

from __future__ import annotations

import math

import torch


def _valid(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    if pred.shape != target.shape:
        raise ValueError(f"pred {tuple(pred.shape)} and target {tuple(target.shape)} differ in shape")
    m = (target > 0) & torch.isfinite(target) & torch.isfinite(pred)
    if mask is not None:
        if mask.shape != target.shape:
            raise ValueError(f"mask {tuple(mask.shape)} does not match target {tuple(target.shape)}")
        m = m & mask.bool()
    return m


def depth_errors(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None = None) -> dict[str, float]:
    """MAE and RMSE (metres) over pixels with ``target > 0`` (and ``mask``).

    Example:
        >>> depth_errors(torch.tensor([1.0, 2.0, 5.0]), torch.tensor([1.0, 4.0, 0.0]))
        {'mae': 1.0, 'rmse': 1.4142135381698608, 'n': 2}
    """
    m = _valid(pred, target, mask)
    n = int(m.sum())
    if n == 0:
        return {"mae": math.nan, "rmse": math.nan, "n": 0}
    e = (pred[m] - target[m]).double()
    return {"mae": float(e.abs().mean()), "rmse": float(torch.sqrt((e * e).mean()).float()), "n": n}


def gaussian_nll(
    mean: torch.Tensor, var: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None = None, min_var: float = 1e-6
) -> float:
    """Mean Gaussian negative log likelihood (nats) of the targets."""
    m = _valid(mean, target, mask)
    if not m.any():
        return math.nan
    v = var[m].double().clamp_min(min_var)
    e = (target[m] - mean[m]).double()
    return float((0.5 * (torch.log(2 * math.pi * v) + e * e / v)).mean())


def coverage(
    mean: torch.Tensor, var: torch.Tensor, target: torch.Tensor, k: float, mask: torch.Tensor | None = None
) -> float:
    """Fraction of targets within ``mean +- k sigma`` (ideal: 0.683 for k=1, 0.954 for k=2)."""
    m = _valid(mean, target, mask)
    if not m.any():
        return math.nan
    return float(((target[m] - mean[m]).abs() <= k * var[m].clamp_min(0).sqrt()).double().mean())


def sparsification_curve(err: torch.Tensor, uncertainty: torch.Tensor, steps: int = 100) -> torch.Tensor:
    """RMSE of the remaining pixels after removing the fraction ``i / steps`` most uncertain, i = 0..steps-1.

    Pixels of equal uncertainty are removed together in proportion: each counts its tie group's mean
    squared error, which is the expected remaining squared error over every order of the ties (a sort
    alone would rank tied pixels arbitrarily, and a densifier with a constant variance over a region,
    such as the fill GPs' windows without data, would get an AUSE that depends on that order)."""
    order = torch.argsort(uncertainty, descending=True, stable=True)
    u = uncertainty[order]
    e2 = (err[order].double()) ** 2
    n = e2.numel()
    if n > 1:
        starts = torch.ones(n, dtype=torch.bool, device=u.device)
        starts[1:] = u[1:] != u[:-1]
        group = torch.cumsum(starts.long(), 0) - 1
        total = torch.zeros(int(group[-1]) + 1, dtype=e2.dtype, device=e2.device).index_add_(0, group, e2)
        e2 = (total / torch.bincount(group).to(e2.dtype))[group]
    # suffix sums give the RMSE of what remains after dropping the first k
    suffix = torch.flip(torch.cumsum(torch.flip(e2, [0]), 0), [0])
    ks = (torch.arange(steps, dtype=torch.float64) / steps * n).long().clamp(max=n - 1)
    remain = (n - ks).double()
    return torch.sqrt(suffix[ks] / remain)


def ause(
    mean: torch.Tensor, var: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None = None, steps: int = 100
) -> float:
    """Area under the sparsification error curve (RMSE-based): the uncertainty's curve minus the
    oracle's (sorted by the true error), averaged over ``steps`` fractions. 0 is a perfect ranking."""
    m = _valid(mean, target, mask)
    if int(m.sum()) < 2:
        return math.nan
    err = (mean[m] - target[m]).abs()
    curve = sparsification_curve(err, var[m], steps)
    oracle = sparsification_curve(err, err, steps)
    return float((curve - oracle).mean())


def uncertainty_metrics(
    mean: torch.Tensor, var: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None = None
) -> dict[str, float]:
    """NLL, +-1 sigma and +-2 sigma coverage, and AUSE in one dict."""
    return {
        "nll": gaussian_nll(mean, var, target, mask),
        "cov1": coverage(mean, var, target, 1.0, mask),
        "cov2": coverage(mean, var, target, 2.0, mask),
        "ause": ause(mean, var, target, mask),
    }
