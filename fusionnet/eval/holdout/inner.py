"""Fitting a GP densifier honestly on the *input* of a ring hold-out: type-II maximum likelihood on
the kept rings' pixels, and hold-out splits *inside* the kept rings (half of them predict the other
half) on which ``fusionnet-fit`` selects hyperparameters and calibrates the variance. The
held-out (scored) rings reach neither.

An inner split widens the gap between input rings, so its errors are those of a sparser sensor.
:func:`scale_matched_split` undoes that: it merges the image's rows by the same factor, so that the
input rings lie as many pixels apart (and the targets as far from them) as in the scored protocol,
and pixel length scales chosen on it carry over."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from fusionnet.data.frame import Frame
from fusionnet.densify.cache import predictive_noise
from fusionnet.densify.contract import densified
from fusionnet.densify.gp_densifier import GPDensifier
from fusionnet.densify.gp_parts import VarianceFactors
from fusionnet.geometry.projection import project_to_depth_map
from fusionnet.progress import track


def fit_on_inputs(
    gp: GPDensifier, greys: list[torch.Tensor], sparses: list[torch.Tensor], iters=120, max_patches=400, seed=0
) -> list[float]:
    """ML-II of ``gp``'s kernel and noise on the patches of several (1, 1, H, W) input maps (any
    sizes: patches of all frames are pooled). Returns the loss history."""
    xs, ys, ls = [], [], []
    g = torch.Generator().manual_seed(seed)
    for grey, sparse in zip(greys, sparses, strict=True):
        pb, mt, _ = gp._gather(grey.double(), sparse.double())
        keep = torch.nonzero(pb.lengths > 0).squeeze(1)
        keep = keep[torch.randperm(keep.numel(), generator=g)[:max_patches]]
        nmax = int(pb.lengths[keep].max())
        xs.append(pb.x_train[keep, :nmax])
        ys.append(pb.y_train[keep, :nmax] - mt[keep, :nmax])
        ls.append(pb.lengths[keep])
    if not xs:
        raise ValueError("no input frame to fit on")
    n = max(x.shape[1] for x in xs)
    x = torch.cat([F.pad(v, (0, 0, 0, n - v.shape[1])) for v in xs])
    y = torch.cat([F.pad(v, (0, n - v.shape[1])) for v in ys])
    return gp.fit_points(x, y, torch.cat(ls), iters=iters)


def split_rings(ring: torch.Tensor, keep_every: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Masks (N,) of the calibration split *within* the input rings ``ring % keep_every == 0``:
    every other input ring predicts the ones in between."""
    inp = (ring % keep_every) == 0
    k = torch.div(ring, keep_every, rounding_mode="floor")
    return inp & (k % 2 == 0), inp & (k % 2 == 1)


def merge_rows(depth: torch.Tensor, factor: int) -> torch.Tensor:
    """(H, W) depth map -> (H // factor, W): each group of ``factor`` rows merged into one (the
    nearest return of the group, as a camera with 1 / factor the vertical resolution would see)."""
    H = depth.shape[0] - depth.shape[0] % factor
    d = depth[:H].reshape(H // factor, factor, -1)
    big = torch.finfo(d.dtype).max
    near = torch.where(d > 0, d, big).amin(1)
    return torch.where(near < big, near, torch.zeros_like(near))


@dataclass
class InnerSplit:
    """A hold-out inside a frame's input rings: ``grey``, ``sparse`` (input) and ``target`` (H', W')."""

    name: str
    grey: torch.Tensor
    sparse: torch.Tensor
    target: torch.Tensor


def masked_split(
    frame: Frame, inputs: torch.Tensor, targets: torch.Tensor, factor: int = 1, name: str | None = None
) -> InnerSplit | None:
    """The split with the returns ``inputs`` (N,) bool as input and ``targets`` as targets (minus the
    pixels an input hits), at ``1 / factor`` of the rows (:func:`merge_rows`, grey averaged over the
    merged rows); None when it has no input or no target pixel."""
    m = int(factor)
    sa = project_to_depth_map(frame.points[inputs], frame.camera, frame.extrinsics)
    tb = project_to_depth_map(frame.points[targets], frame.camera, frame.extrinsics)
    if m > 1:
        sa, tb = merge_rows(sa, m), merge_rows(tb, m)
    tb = torch.where(sa > 0, torch.zeros_like(tb), tb)
    if not (sa > 0).any() or not (tb > 0).any():
        return None
    g = frame.grey[: m * sa.shape[0]].reshape(sa.shape[0], m, -1).mean(1)
    return InnerSplit(frame.name if name is None else name, g, sa, tb)


def scale_matched_split(frame: Frame, keep_every: int, factor: int = 2, offset: int = 0) -> InnerSplit:
    """A hold-out inside the scored protocol's input rings (``ring % keep_every == 0``; no other ring
    is read) that looks like the scored protocol: input rings ``ring % (keep_every * factor) == 0``,
    targets the other input rings, at ``1 / factor`` of the rows (grey averaged over the merged rows).
    The input rings then lie as many pixels apart as in the scored protocol (the targets sit at the
    middle of the gaps, where the scored returns of a 1-in-4 protocol sit at 1, 2 and 3 rings). A
    larger factor squeezes the scene itself: on the KITTI frames factor 3 and 4 gave inner RMSEs of
    3.9 and 5.2 m against 2.9 for 2, and factor 4 calibrated a variance scale of 19.9 against 0.15.

    Raises:
        ValueError: when the frame has no ring index, or the split leaves no input or no target.
    """
    if frame.ring is None:
        raise ValueError(f"{frame.name}: no ring index (use fusionnet.geometry.estimate_rings first)")
    m = int(factor)
    if m < 2 or keep_every < 1 or not 0 <= offset < keep_every:
        raise ValueError(
            f"need keep_every >= 1, factor >= 2 and 0 <= offset < keep_every, got {keep_every}, {m}, {offset}"
        )
    inp = frame.ring % keep_every == offset
    a = inp & ((frame.ring - offset) % (keep_every * m) == 0)
    split = masked_split(frame, a, inp & ~a, m)
    if split is None:
        raise ValueError(f"{frame.name}: the inner split (1 ring in {keep_every * m}) has no input or no target")
    return split


def leave_one_out_splits(frame: Frame, keep_every: int = 2, factor: int = 2) -> list[InnerSplit]:
    """Inner splits for a leave-one-out protocol (each ring scored with all others as input): the
    sub-sensor of rings ``ring % keep_every == 0`` (no other ring is read), each of its rings held out
    in turn from the others, at ``1 / factor`` of the rows (nearest return of each row group, grey
    averaged) so that a held-out ring lies about as many pixels from its neighbours as a scored ring
    from its own. The rings ``ring % keep_every != 0`` stay a clean hold-out for the evaluation
    (``data.loo_rings``). On the VLP-16 sweep this split selected a GP that beats DCT there (RMSE 3.692
    vs 3.985) where :func:`scale_matched_split` selected one that did not (4.004).

    Raises:
        ValueError: when the frame has no ring index, or the sub-sensor has fewer than 3 rings.
    """
    if frame.ring is None:
        raise ValueError(f"{frame.name}: no ring index (use fusionnet.geometry.estimate_rings first)")
    m = int(factor)
    if m < 1 or keep_every < 1:
        raise ValueError(f"need keep_every >= 1 and factor >= 1, got {keep_every}, {m}")
    sub = sorted(int(r) for r in torch.unique(frame.ring) if int(r) % keep_every == 0)
    if len(sub) < 3:
        raise ValueError(f"{frame.name}: the sub-sensor (rings % {keep_every} == 0) has {len(sub)} rings, need 3")
    out = []
    for held in sub:  # a ring outside the image gives no split
        inp = (frame.ring % keep_every == 0) & (frame.ring != held)
        split = masked_split(frame, inp, frame.ring == held, m, f"{frame.name}:ring{held}")
        if split is not None:
            out.append(split)
    if not out:
        raise ValueError(f"{frame.name}: no ring of the sub-sensor reaches the image")
    return out


def score_splits(module, splits: Iterable[InnerSplit]) -> dict:
    """Pooled ``rmse`` of ``module`` over splits, the standardised errors ``z`` (when it has a
    variance; the predictive one, ``predictive_noise_var`` added), ``prior`` (for a GP: which of
    them lie in windows without data, else all False) and the per-split RMSEs."""
    se, n, per, zs, priors = 0.0, 0, [], [], []
    with torch.inference_mode():
        for s in splits:
            g, sp = s.grey[None, None], s.sparse[None, None]
            out = densified(module, g, sp)
            d, v, pm = out.depth, out.variance, out.prior_mask
            m = s.target > 0
            e = (d[0, 0][m] - s.target[m]).double()
            se += float(e.square().sum())
            n += int(m.sum())
            per.append(float(e.square().mean().sqrt()) if m.any() else math.nan)
            if v is not None:
                var = v[0, 0][m].double() + float(predictive_noise(module, v))
                zs.append(e / var.clamp_min(1e-12).sqrt())
                priors.append(pm[0, 0][m] if pm is not None else torch.zeros_like(e, dtype=torch.bool))
    if n == 0:
        raise ValueError("the inner splits have no target pixel")
    z = torch.cat(zs) if zs else None
    return {"rmse": math.sqrt(se / n), "per_split": per, "z": z, "prior": torch.cat(priors) if zs else None}


def range_scaled_sd(depth: torch.Tensor, var: torch.Tensor, range_power: float = 0.0) -> torch.Tensor:
    """The standard deviation an interval calibration works in: ``sqrt(var) * max(depth, 1 m) ^
    range_power`` (``range_power = 1``: errors proportional to range, as the metric gap between
    rings grows with it; 0: the densifier's sd as it is)."""
    sd = var.clamp_min(1e-12).sqrt()
    return sd * depth.clamp_min(1.0) ** range_power if range_power else sd


def input_reference_scale(
    module, frame: Frame, keep_every: int, offset: int = 0, factor: int = 2, range_power: float = 0.0
) -> float:
    """How hard a frame is for ``module``, from its *input* rings alone: the 68.27 % quantile of
    ``|error| / sd`` on the frame's :func:`scale_matched_split` (``sd`` the predictive one, through
    :func:`range_scaled_sd`). Dividing a frame's standardised errors by it before pooling frames
    lets interval calibrations carry over between frames of different difficulty (KITTI: the scored
    quantile varies 2.4x between frames, its ratio to this one 1.6x). Needs no held-out return, so
    it is available on new frames.

    Raises:
        ValueError: when the split has no target or ``module`` no variance.
    """
    s = scale_matched_split(frame, keep_every, factor, offset)
    with torch.inference_mode():
        d, v = module(s.grey[None, None], s.sparse[None, None])
    if v is None:
        raise ValueError("the densifier has no variance: no reference scale")
    m = s.target > 0
    var = v[0, 0][m].double() + float(predictive_noise(module, v))
    z = (d[0, 0][m].double() - s.target[m].double()) / range_scaled_sd(d[0, 0][m].double(), var, range_power)
    return math.sqrt(variance_scale_for(z))


def predictive_interval(
    module, grey: torch.Tensor, sparse: torch.Tensor, intervals, level: float, reference: float | None = None
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(depth, lower, upper)`` (B, 1, H, W): ``module``'s depth and the central ``level``
    interval of a measurement under ``intervals`` (a
    :class:`~fusionnet.metrics.intervals.StudentTIntervals`, e.g. from a run's ``intervals.json``
    via ``load_intervals``), its sd built as the calibration built it: the predictive sd
    (``predictive_noise_var`` added), :func:`range_scaled_sd` with the fit's ``range_power``, times
    ``reference`` (the frame's :func:`input_reference_scale`) for a ``reference="inner_q68"`` fit.

    Raises:
        ValueError: ``module`` has no variance, or the fit needs a reference that is not given.
    """
    if intervals.reference == "inner_q68" and reference is None:
        raise ValueError(
            "these intervals were fitted in units of each frame's reference scale: pass "
            "reference=input_reference_scale(module, frame, keep_every)"
        )
    with torch.inference_mode():
        d, v = module(grey, sparse)
    if v is None:
        raise ValueError("the densifier has no variance: no interval")
    var = v + predictive_noise(module, v)
    sd = range_scaled_sd(d, var, intervals.range_power)
    if intervals.reference == "inner_q68":
        sd = sd * float(reference)
    lo, hi = intervals.interval(d, sd.square(), level)
    return d, lo, hi


def grid_search(make: Callable[[dict], torch.nn.Module], grid: dict[str, list], splits: list[InnerSplit]):
    """Every combination of ``grid`` (name -> values) built by ``make(params)`` and scored on
    ``splits`` (pooled RMSE; ``per_split``: each split's). Returns ``(best params, rows)``, rows sorted
    best first."""
    if not splits:
        raise ValueError("no inner split to select on")
    keys = list(grid)
    rows = []
    combos = list(itertools.product(*(grid[k] for k in keys)))
    for values in track(combos, "GP fit: grid settings", unit="setting"):
        params = dict(zip(keys, values, strict=True))
        res = score_splits(make(params), splits)
        rows.append({**params, "rmse": res["rmse"], "per_split": res["per_split"]})
    rows.sort(key=lambda r: r["rmse"])
    return {k: rows[0][k] for k in keys}, rows


def tied_with_best(rows: list[dict], rtol: float = 1e-9) -> list[dict]:
    """The rows of :func:`grid_search` (sorted) whose RMSE equals the best's (to ``rtol``): more than
    one means the inner split could not tell those settings apart, and the first was taken by order
    (a GP whose windows see no data there returns its fill whatever its kernel)."""
    if not rows:
        return []
    best = rows[0]["rmse"]
    return [r for r in rows if abs(r["rmse"] - best) <= rtol * max(abs(best), 1e-12)]


def variance_scale_for(z: torch.Tensor, level: float = 0.6827) -> float:
    """The factor on the variance that puts a fraction ``level`` of the standardised errors ``z``
    inside ±1σ (the ``level`` quantile of ``|z|``, squared)."""
    if z.numel() == 0:
        raise ValueError("no standardised error to calibrate on")
    q = float(torch.quantile(z.abs().double(), level))
    return max(q * q, 1e-6)


MIN_TARGETS = 100
SPREADS = (0.0, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0)


def calibrate_intervals(gp: GPDensifier, splits: list[InnerSplit], spreads=SPREADS) -> dict:
    """Fit the GP's variance factors (``gp.variance_factors``: ``spread``, ``scale``) on inner splits,
    on the targets in windows with data: for each spread weight the scale that puts 68.3 % of the
    standardised errors inside ±1σ, keeping the weight whose ±2σ coverage is nearest 95.4 % (one
    scale cannot fix both when errors are heavy-tailed; the spread term makes the variance large
    where the errors are). Then its ``prior_scale`` the same way on the targets in windows without
    data (kept equal to ``scale`` when there are fewer than ``MIN_TARGETS``; with fewer targets in
    windows with data, all targets set the shared scale). Returns the table."""
    rows, runs = [], []
    for b in spreads:
        gp.variance_factors = VarianceFactors(scale=1.0, spread=float(b))
        res = score_splits(gp, splits)
        if res["z"] is None:
            raise ValueError("the densifier has no variance to calibrate")
        z = res["z"][~res["prior"]]
        if z.numel() < MIN_TARGETS:  # too few targets near data: one scale from all of them
            z = res["z"]
        a = variance_scale_for(z)
        cov2 = float((z.abs() < 2 * math.sqrt(a)).double().mean())
        rows.append({"spread": float(b), "scale": a, "cov2": cov2})
        runs.append(res)
    k = min(range(len(rows)), key=lambda i: abs(rows[i]["cov2"] - 0.9545))
    best, res = dict(rows[k]), runs[k]  # that run had both scales at 1: its z serve the prior windows too
    zp = res["z"][res["prior"]]
    enough = zp.numel() >= MIN_TARGETS and int((~res["prior"]).sum()) >= MIN_TARGETS
    best["prior_scale"] = variance_scale_for(zp) if enough else best["scale"]
    best["n_prior_targets"] = int(zp.numel())
    gp.variance_factors = VarianceFactors(best["scale"], best["spread"], best["prior_scale"])
    return {"best": best, "rows": rows}


__all__ = [
    "calibrate_intervals",
    "InnerSplit",
    "input_reference_scale",
    "range_scaled_sd",
    "fit_on_inputs",
    "leave_one_out_splits",
    "grid_search",
    "masked_split",
    "merge_rows",
    "predictive_interval",
    "scale_matched_split",
    "score_splits",
    "split_rings",
    "tied_with_best",
    "variance_scale_for",
]
