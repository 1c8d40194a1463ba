"""Hold-out rows with calibrated predictive intervals, and frames pooled (``fusionnet-eval`` on real data)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch

from fusionnet.eval.tables import markdown_table
from fusionnet.metrics.intervals import StudentTIntervals, leave_one_out_intervals, load_intervals, save_intervals

XCAL = ":xcal"  # suffix of the rows with leave-one-frame-out Student-t intervals
SCAL = ":scal"  # ... leave-one-image-sector-out
TCAL = ":tcal"  # ... intervals loaded from a file (eval.intervals_file), fitted elsewhere
INTERVAL_CALIBRATIONS = ("frame", "sector", "none")
POOLED_COLUMNS = ("method", "frames", "mae", "rmse", "nll", "cov1", "cov2", "n_points")


class Scored(NamedTuple):
    """One frame's scored returns of one method with a variance."""

    row: dict  # the frame's row
    error: torch.Tensor  # prediction - target (float64)
    variance: torch.Tensor  # in the calibration's units (range_scaled_sd squared)
    sector: torch.Tensor  # image column sector of each return
    reference: float | None = None  # the frame's input-only reference scale
    predictive_variance: torch.Tensor | None = None  # the densifier's own (None: = variance)

    def z(self) -> torch.Tensor:
        """Standardised errors in the densifier's own predictive sd (calibration curves)."""
        v = self.variance if self.predictive_variance is None else self.predictive_variance
        return self.error / v.double().clamp_min(1e-12).sqrt()

    def cal_z(self, divisor: float = 1.0) -> torch.Tensor:
        """Standardised errors in the calibration's sd, divided by ``divisor`` (a reference scale)."""
        return self.error / self.variance.double().clamp_min(1e-12).sqrt() / divisor


def check_calibration(unit: str, sectors: int) -> None:
    """Raise ``ValueError`` for an unknown ``unit`` or fewer than 2 ``sectors``."""
    if unit not in INTERVAL_CALIBRATIONS:
        raise ValueError(f"unknown interval_calibration {unit!r}; use one of {INTERVAL_CALIBRATIONS}")
    if isinstance(sectors, bool) or not isinstance(sectors, int) or sectors < 2:
        raise ValueError(f"interval_sectors must be an integer >= 2, got {sectors!r}")


def _divisors(runs: list) -> tuple[list[float], str]:
    """Per frame the divisor of its standardised errors: its input-only reference scale when every
    frame of the method has one (intervals ``reference="inner_q68"``), else 1."""
    refs = [run.reference for run in runs]
    if all(r is not None and r > 0 for r in refs):
        return [float(r) for r in refs], "inner_q68"
    return [1.0] * len(runs), "none"


def with_calibrated_rows(rows: list[dict], scored: dict, unit: str, sectors: int, block: int = 1) -> list[dict]:
    """``rows`` with a calibrated-interval row after each row with a variance; ``scored[method]``
    lists a :class:`Scored` per frame. ``unit``
    ``frame``: rows ``depth:<name>:xcal``, the same predictions scored with Student-t intervals fitted
    on the *other* frames' scored returns (leave one frame out, :func:`leave_one_out_intervals`;
    columns ``dof`` and ``interval_scale`` give the fit; errors and AUSE are the row's). ``sector``:
    rows ``:scal``, the units left out being ``sectors`` equal column blocks of each frame (spatial
    cross-validation; on one frame the same scene calibrates itself elsewhere, a weaker claim than
    other frames). When every frame has an input-only reference scale, each frame's standardised
    errors are divided by its own before pooling (the fit's ``reference`` is ``inner_q68``): the
    intervals then follow a frame's difficulty. Each added row's ``intervals`` field says which
    (``frame`` / ``sector``; the rows scored with the densifier's own variance have ``model``).
    Methods with fewer than 2 units get no row. ``block``:
    with ``frame``, the units are blocks of that many consecutive frames (consecutive sweeps are
    near-duplicates: leaving one out alone is nearly in-sample)."""
    if isinstance(block, bool) or not isinstance(block, int) or block < 1:
        raise ValueError(f"interval_block must be an integer >= 1 (frames per left-out block), got {block!r}")
    extra: dict[int, dict] = {}
    suffix = XCAL if unit == "frame" else SCAL
    for runs in scored.values():
        div, reference = _divisors(runs)
        zs, labels = [], []
        for k, run in enumerate(runs):
            zs.append(run.cal_z(div[k]))
            labels.append(torch.full_like(run.sector, k // block) if unit == "frame" else k * sectors + run.sector)
        z, lab = torch.cat(zs), torch.cat(labels)
        if int(torch.unique(lab).numel()) < 2:
            continue
        try:
            fits = leave_one_out_intervals(z, lab, reference)
        except ValueError:  # too few or all-zero errors somewhere: no calibrated row for this method
            continue
        start = 0
        for k, run in enumerate(runs):
            row, e, v = run.row, run.error, run.variance
            own = lab[start : start + zs[k].numel()]
            start += zs[k].numel()
            cols: dict[str, list] = {"nll": [], "cov1": [], "cov2": []}
            for u in torch.unique(own).tolist():  # each unit scored with its own intervals
                m = own == u
                for key, val in fits[u].metrics(e[m], v[m].double() * div[k] ** 2).items():
                    cols[key].append((val, int(m.sum())))
            x = {**row, "method": row["method"] + suffix, "intervals": unit}
            x.update({key: sum(a * n for a, n in vals) / zs[k].numel() for key, vals in cols.items()})
            if unit == "frame":
                x.update(dof=fits[k // block].dof, interval_scale=fits[k // block].scale)
            if reference != "none":
                x["interval_reference"] = div[k]
            extra[id(row)] = x
    out = []
    for r in rows:
        out.append(r)
        if id(r) in extra:
            out.append(extra[id(r)])
    return out


def with_fixed_rows(rows: list[dict], scored: dict, fits: dict[str, StudentTIntervals]) -> list[dict]:
    """``rows`` with a row ``depth:<name>:tcal`` after each row of a method ``name`` in ``fits``:
    its errors scored with those (given, e.g. loaded) intervals (with a ``reference="inner_q68"``
    fit, the frame's own input-only reference scale applied first).

    Raises:
        ValueError: a fit needs a reference scale the run does not have (another protocol).
    """
    extra: dict[int, dict] = {}
    for method, runs in scored.items():
        t = fits.get(method.removeprefix("depth:"))
        if t is None:
            continue
        for run in runs:
            row, e, v, ref = run.row, run.error, run.variance, run.reference
            d = 1.0
            if t.reference == "inner_q68":
                if ref is None:
                    raise ValueError(
                        f"{method}: its intervals need the frame's input reference scale (reference inner_q68), "
                        "which this protocol does not give (keep-every protocols only)"
                    )
                d = float(ref)
            x = {**row, "method": row["method"] + TCAL, "intervals": "file", **t.metrics(e, v.double() * d**2)}
            extra[id(row)] = {**x, "dof": t.dof, "interval_scale": t.scale, "interval_reference": d}
    return [y for r in rows for y in ([r, extra[id(r)]] if id(r) in extra else [r])]


def fit_all(scored: dict) -> dict[str, StudentTIntervals]:
    """Per method (its name without ``depth:``), the intervals fitted on every frame's scored
    returns (each frame's divided by its reference scale when all have one): what a user deploys on
    new frames (methods with too few returns are left out)."""
    out = {}
    for method, runs in scored.items():
        div, reference = _divisors(runs)
        z = torch.cat([run.cal_z(d) for run, d in zip(runs, div, strict=True)])
        try:
            out[method.removeprefix("depth:")] = StudentTIntervals.fit(z, reference)
        except ValueError:  # too few (or all-zero) errors to fit on
            continue
    return out


def pooled(rows: list[dict]) -> dict:
    """Per-point pooling of per-frame rows: MAE, NLL and coverages weighted by points, RMSE from
    the pooled squared error, AUSE averaged over the rows that have one, time median."""
    n = np.array([r["n_points"] for r in rows], float)
    w = n / max(n.sum(), 1)
    out = {"n_points": int(n.sum()), "ms": float(np.median([r["ms"] for r in rows]))}
    for k in ("mae", "nll", "cov1", "cov2"):
        out[k] = float(np.sum(w * np.array([r.get(k, math.nan) for r in rows], float)))
    out["rmse"] = float(math.sqrt(np.sum(w * np.array([r["rmse"] for r in rows], float) ** 2)))
    a = np.array([r.get("ause", math.nan) for r in rows], float)
    out["ause"] = float(a[np.isfinite(a)].mean()) if np.isfinite(a).any() else math.nan
    return out


def pooled_rows(rows: list[dict]) -> list[dict]:
    """:func:`pooled` per method, over its frames (rows with an ``error`` are left out)."""
    by: dict[str, list[dict]] = {}
    for r in rows:
        if "error" not in r and r.get("n_points"):
            by.setdefault(r["method"], []).append(r)
    return [{"method": m, "frames": len(rs), **pooled(rs)} for m, rs in by.items()]


def save_fitted(path: Path, scored: dict, range_power: float = 0.0, **meta) -> Path | None:
    """:func:`fit_all` written by :func:`~fusionnet.metrics.intervals.save_intervals` (with ``meta``)
    for new frames of the same sensor (``eval.intervals_file``); None when no method has a variance."""
    fits = {k: dataclasses.replace(t, range_power=range_power) for k, t in fit_all(scored).items()}
    if not fits:
        return None
    note = "every scored return of these frames (not a hold-out estimate: that is the :xcal / :scal rows)"
    return save_intervals(path, fits, fitted_on=note, **meta)


def interval_notes(rows: list[dict], calibration: str, sectors: int, fixed: bool) -> str:
    """The results.md part on pooled frames and calibrated rows."""
    md = ""
    if len({r.get("frame") for r in rows}) > 1:
        md += "\n\n## All frames pooled\n\n" + markdown_table(pooled_rows(rows), POOLED_COLUMNS)
    if calibration != "none":
        unit = "frames'" if calibration == "frame" else f"image sectors' (1/{sectors} of the columns)"
        md += (
            f"\n\nRows `{XCAL if calibration == 'frame' else SCAL}`: the same depth, its intervals a Student-t "
            f"fitted on the other {unit} scored returns; cov1 / cov2 of its central 68.27 % / 95.45 % intervals."
        )
    if fixed:
        md += f"\n\nRows `{TCAL}`: the same depth, its intervals the Student-t of `eval.intervals_file`."
    return md


def range_power(ev) -> float:
    """``eval.interval_range_power``, checked (:func:`check_range_power`)."""
    return check_range_power(ev.interval_range_power)


def check_range_power(power) -> float:
    """A range power, checked (a number >= 0)."""
    if isinstance(power, bool) or not isinstance(power, int | float) or not 0 <= power < math.inf:
        raise ValueError(
            f"eval.interval_range_power must be a number >= 0 (1: errors in proportion to range), got {power!r}"
        )
    return float(power)


def fixed_intervals(
    intervals_file: str | None, power: float, densifiers: dict
) -> tuple[dict[str, StudentTIntervals] | None, float]:
    """``(intervals of eval.intervals_file or None, the range power)`` for a run of ``densifiers``;
    a file naming none of them, or one fitted with another range power, is an error (before anything
    is evaluated)."""
    power = check_range_power(power)
    if not intervals_file:
        return None, power
    fixed = load_intervals(intervals_file)
    if not set(fixed) & set(densifiers):
        raise ValueError(
            f"eval.intervals_file={intervals_file} has intervals for {sorted(fixed)}, none of the "
            f"densifiers evaluated here ({sorted(densifiers)})"
        )
    if any(t.range_power != power for t in fixed.values()):
        raise ValueError(
            f"eval.intervals_file was fitted with range powers {sorted({t.range_power for t in fixed.values()})}, "
            f"this run uses eval.interval_range_power={power}: set it to the file's"
        )
    return fixed, power
