"""Beam hold-out on real LiDAR (``data=kitti_object|vlp16_sample|nuscenes|sequence``): every
densifier fills the image from the kept rings and is scored at the held-out rings' returns (no
dense ground truth needed). Methods without a variance report NaN for the uncertainty metrics."""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from fusionnet.checks import check_flag, check_number
from fusionnet.data.frame import Frame
from fusionnet.data.holdout import HOLDOUTS, Blocks, HoldoutProtocol, KeepEvery, LeaveOneOut
from fusionnet.data.sources import holdout_frames
from fusionnet.densify.cache import predictive_noise
from fusionnet.densify.contract import Fittable, checked_output, fill_prior
from fusionnet.eval.holdout.inner import input_reference_scale, range_scaled_sd
from fusionnet.eval.holdout.intervals import (
    INTERVAL_CALIBRATIONS,
    Scored,
    check_calibration,
    check_range_power,
    fixed_intervals,
    interval_notes,
    save_fitted,
    with_calibrated_rows,
    with_fixed_rows,
)
from fusionnet.eval.tables import SPREAD_COLUMNS, coverage_spread, markdown_table
from fusionnet.eval.tasks.common import Log, write_results
from fusionnet.metrics.depth import depth_errors, uncertainty_metrics
from fusionnet.progress import track
from fusionnet.viz.figures import fig_real

HOLDOUT_COLUMNS = ("frame", "method", "mae", "rmse", "nll", "cov1", "cov2", "ause", "ms", "n_points")
RANGE_COLUMNS = ("frame", "method", "rmse_0_20", "rmse_20_40", "rmse_40_inf", "n_0_20", "n_20_40", "n_40_inf")

if TYPE_CHECKING:
    from fusionnet.eval.parts import EvalParts


RANGE_BINS = ((0.0, 20.0), (20.0, 40.0), (40.0, math.inf))


def range_bin_errors(pred: torch.Tensor, target: torch.Tensor, bins=RANGE_BINS) -> dict:
    """MAE, RMSE and count per target-range bin: keys ``mae_0_20``, ``rmse_0_20``, ``n_0_20``, ...
    (``inf`` for an open bin; NaN errors for an empty one)."""
    out = {}
    for lo, hi in bins:
        tag = f"{lo:g}_{hi:g}"
        m = (target >= lo) & (target < hi)
        e = (pred[m] - target[m]).double()
        n = int(m.sum())
        out[f"mae_{tag}"] = float(e.abs().mean()) if n else math.nan
        out[f"rmse_{tag}"] = float(e.pow(2).mean().sqrt()) if n else math.nan
        out[f"n_{tag}"] = n
    return out


def _run_splits(module, grey, splits, dtype, noisy_variance: bool, bar=None):
    """Predictions, variances, targets and image columns at the target pixels of every split, and
    the times (ms); ``bar`` (a tqdm) advances by one per split."""
    preds, vars_, targets, cols, times = [], [], [], [], []
    for k, split in enumerate(splits):
        sparse = split.sparse[None, None].to(dtype)
        with torch.inference_mode():
            if k == 0:
                module(grey, sparse)  # warm-up (allocations, thread pools), once per frame and method
            t0 = time.perf_counter()
            out = module(grey, sparse)
            times.append((time.perf_counter() - t0) * 1e3)
        depth, var = checked_output(module, out, sparse)
        m = split.target > 0
        preds.append(depth[0, 0][m])
        targets.append(split.target.to(dtype)[m])
        cols.append(torch.nonzero(m)[:, 1])
        if var is not None:
            v = var[0, 0]
            if noisy_variance:
                v = v + predictive_noise(module, v)
            vars_.append(v[m])
        if bar is not None:
            bar.update(1)
    return preds, vars_, targets, cols, times


def _score(row: dict, preds, vars_, targets, times, sector: torch.Tensor, range_power: float = 0.0):
    """Fill ``row``'s metrics; the :class:`Scored` of its returns when it has a variance (the
    variance there in the units of the interval calibration, :func:`range_scaled_sd`)."""
    pred, target = torch.cat(preds), torch.cat(targets)
    row["ms"] = round(float(np.median(times)), 1)
    err = depth_errors(pred, target)
    row.update(mae=err["mae"], rmse=err["rmse"], n_points=err["n"])
    row.update(range_bin_errors(pred, target))
    if not vars_:
        row.update(nll=math.nan, cov1=math.nan, cov2=math.nan, ause=math.nan)
        return None
    var = torch.cat(vars_)
    row.update(uncertainty_metrics(pred, var, target))
    cal_var = range_scaled_sd(pred.double(), var.double(), range_power).square()
    return Scored(row, (pred - target).double(), cal_var, sector, None, var)


def _reference(module, frame: Frame, protocol: HoldoutProtocol, range_power: float) -> float | None:
    """:func:`input_reference_scale` of the frame (its input rings only), None where the protocol's
    input is not rings or the frame has no such split."""
    if protocol.input_rings is None:
        return None
    try:
        return input_reference_scale(module, frame, *protocol.input_rings, range_power=range_power)
    except ValueError:
        return None


def _row(dataset: str, frame: str, densifier: str, **extra) -> dict:
    """A hold-out row: what it is as fields (its densifier, intervals from the model) and ``extra``."""
    return {"dataset": dataset, "frame": frame, "method": f"depth:{densifier}", "densifier": densifier,
            "intervals": "model", **extra}  # fmt: skip


@dataclass(frozen=True)
class RunIntervals:
    """How one hold-out run calibrates intervals (:meth:`IntervalSettings.for_run` resolves the
    configuration's into it): ``calibration`` frame | sector | none (Student-t intervals fitted on
    other frames' or sectors' scored returns, :mod:`fusionnet.eval.holdout.intervals`), over
    ``sectors`` column sectors or blocks of ``block`` frames; ``range_power``: the calibrated rows'
    sd is the predictive sd times ``max(depth, 1 m) ^ power``
    (:func:`~fusionnet.eval.holdout.inner.range_scaled_sd`); ``reference``: each frame's
    input-only reference scale per method with a variance where the protocol's input is rings
    (:func:`~fusionnet.eval.holdout.inner.input_reference_scale`; row column
    ``interval_reference``), by which the frame calibration divides that frame's standardised errors;
    ``fixed``: given intervals (name -> intervals: rows ``:tcal``). The default: no calibration."""

    calibration: str = "none"
    sectors: int = 8
    block: int = 1
    range_power: float = 1.0
    reference: bool = False
    fixed: dict | None = field(default=None, compare=False)

    def __post_init__(self):
        check_calibration(self.calibration, self.sectors)
        check_number("eval.interval_block", self.block, 1, integer=True)
        object.__setattr__(self, "range_power", check_range_power(self.range_power))
        check_flag("eval.interval_adaptive", self.reference)


DEFAULT_PROTOCOL = KeepEvery()
"""1 ring in 4 as the input (:func:`evaluate_holdout`'s default)."""
NO_INTERVALS = RunIntervals()
"""No interval calibration (:func:`evaluate_holdout`'s default)."""


def evaluate_holdout(
    frames: Iterable[Frame],
    densifiers: dict[str, nn.Module],
    protocol: HoldoutProtocol = DEFAULT_PROTOCOL,
    dataset: str = "",
    intervals: RunIntervals = NO_INTERVALS,
    scored: dict | None = None,
    fit_iters: int = 0,
    dtype: torch.dtype = torch.float32,
    noisy_variance: bool = True,
) -> list[dict]:
    """One row per (frame, method): ``dataset, frame, method, mae, rmse, nll, cov1, cov2, ause, ms, n_points``.

    Args:
        frames: frames with a ``ring`` index (but for :class:`~fusionnet.data.holdout.Blocks`).
        densifiers: name -> ``forward(grey, sparse) -> (depth, var)``.
        protocol: the split of each frame's returns into input and scored targets
            (:class:`~fusionnet.data.holdout.KeepEvery`, ``LeaveOneOut``, ``Blocks``); the errors of a
            frame's splits are pooled.
        intervals: how intervals are calibrated (:class:`RunIntervals`).
        scored: if given, filled with ``method -> [Scored, ...]`` (errors and variances of every
            scored return, one per frame; :class:`~fusionnet.eval.holdout.intervals.Scored`).
        fit_iters: if > 0, fit a copy of each GP by type-II ML on the frame's *input* returns first.
        noisy_variance: score the predictive variance of a *measurement* (latent + ``sigma_n^2``).
    """
    if not isinstance(intervals, RunIntervals):
        raise ValueError(f"intervals must be RunIntervals, got {type(intervals).__name__}")
    iv = intervals
    rows = []
    scored = {} if scored is None else scored
    for frame in track(frames, f"hold-out {dataset}"):
        splits = protocol.splits(frame)
        if not any(bool((s.sparse > 0).any()) for s in splits):
            raise ValueError(f"{frame.name}: no input pixel (no LiDAR return lands in the image)")
        if not any(bool((s.target > 0).any()) for s in splits):
            raise ValueError(f"{frame.name}: no scored return (the held-out rings do not reach the image)")
        grey = frame.grey[None, None].to(dtype)
        # one step per (method, split): a leave-one-out frame is 16+ splits per method
        bar = tqdm(total=len(densifiers) * len(splits), desc=frame.name, unit="split", leave=False, disable=None)
        for name, module in densifiers.items():
            bar.set_postfix_str(name)
            try:  # one failing method is reported in its row; the others still run
                if fit_iters > 0 and isinstance(module, Fittable):
                    module = copy.deepcopy(module)
                    module.fit(grey, splits[0].sparse[None, None].to(dtype), iters=fit_iters, max_patches=512)
                preds, vars_, targets, cols, times = _run_splits(module, grey, splits, dtype, noisy_variance, bar)
            except Exception as e:
                msg = f"{type(e).__name__}: {e}"
                print(f"{frame.name}: depth:{name} failed ({msg})", flush=True)
                rows.append(_row(dataset, frame.name, name, error=msg))
                continue
            row = _row(dataset, frame.name, name, protocol=protocol.kind)
            sector = torch.cat(cols) * iv.sectors // frame.grey.shape[-1]
            entry = _score(row, preds, vars_, targets, times, sector, iv.range_power)
            if entry is not None:
                ref = _reference(module, frame, protocol, iv.range_power) if iv.reference else None
                scored.setdefault(row["method"], []).append(entry._replace(reference=ref))
            rows.append(row)
        bar.close()
    if iv.calibration != "none":
        rows = with_calibrated_rows(rows, scored, iv.calibration, iv.sectors, iv.block)
    return with_fixed_rows(rows, scored, iv.fixed) if iv.fixed else rows


@dataclass(frozen=True)
class IntervalSettings:
    """How the hold-out calibrates intervals (``eval.interval_*``, ``eval.intervals_file``; the same
    defaults), checked when built: ``calibration`` frame | sector | none | auto (frame with 2 or more
    frames, else sector); ``range_power``: sd x max(depth, 1 m)^power before fitting; ``adaptive``:
    divide each frame's standardised errors by its input-only reference scale; ``file``: a run's
    ``intervals.json`` to score with. :meth:`for_run` resolves them for a set of frames."""

    calibration: str = "auto"
    sectors: int = 8
    block: int = 1
    range_power: float = 1.0
    adaptive: bool = True
    file: str | None = None

    def __post_init__(self):
        if self.calibration not in ("auto", *INTERVAL_CALIBRATIONS):
            raise ValueError(
                f"eval.interval_calibration must be one of {['auto', *INTERVAL_CALIBRATIONS]}, got {self.calibration!r}"
            )
        check_number("eval.interval_sectors", self.sectors, 2, integer=True)
        check_number("eval.interval_block", self.block, 1, integer=True)
        object.__setattr__(self, "range_power", check_range_power(self.range_power))
        check_flag("eval.interval_adaptive", self.adaptive)

    def resolved(self, n_frames: int, name: str, log: Log) -> str:
        """The calibration for a set of ``n_frames`` frames (``auto`` and ``frame`` on one frame resolved)."""
        if self.calibration == "auto":  # other frames where there are some, else other parts of the image
            return "frame" if n_frames > 1 else "sector"
        if self.calibration == "frame" and n_frames < 2:
            log(f"{name}: one frame, no other frame to calibrate intervals on (eval.interval_calibration=sector)")
            return "none"
        return self.calibration

    def for_run(self, n_frames: int, name: str, log: Log, densifiers: dict) -> RunIntervals:
        """The :class:`RunIntervals` of a run of ``densifiers`` on ``n_frames`` frames: the calibration
        resolved, the intervals of ``file`` loaded (its range power then applies)."""
        fixed, power = fixed_intervals(self.file, self.range_power, densifiers)
        return RunIntervals(self.resolved(n_frames, name, log), self.sectors, self.block, power, self.adaptive, fixed)


class HoldoutEvaluation:
    """``fusionnet-eval data=<real set>``: the beam hold-out table (+ one figure per frame).

    Built from ``configs/task/holdout.yaml`` (every setting named there, from the data and eval
    configs) and checked here, before a frame is read: ``name`` of the set, the ``protocol``
    (:func:`fusionnet.data.holdout.holdout_protocol` of ``data.protocol``, ``holdout``,
    ``keep_every``, ``ring_offset``, ``loo_rings``, ``block``), ``holdout`` and ``bands`` (which
    frames' rings: :func:`~fusionnet.data.sources.holdout_frames`), the sensor's fitted GP run beside
    the densifiers (``sensor_gp``), ``fit_iters``, ``fill_rows``, ``figures`` / ``figure_densifier``
    and the :class:`IntervalSettings`. :meth:`run` reads only the frames and the densifiers from the
    configuration.
    """

    def __init__(
        self,
        *,
        name: str,
        protocol: HoldoutProtocol,
        holdout: str,
        bands: int,
        sensor_gp: str | None,
        fit_iters: int,
        fill_rows: bool,
        figures: bool,
        figure_densifier: str | None,
        intervals: IntervalSettings,
    ):
        if not callable(getattr(protocol, "splits", None)):
            raise ValueError(f"protocol must be a hold-out protocol (fusionnet.data.holdout), got {protocol!r}")
        if holdout not in HOLDOUTS:
            raise ValueError(f"data.holdout must be one of {list(HOLDOUTS)}, got {holdout!r}")
        if (holdout == "blocks") != isinstance(protocol, Blocks):
            raise ValueError(f"data.holdout={holdout} does not go with the protocol {protocol!r}")
        self.bands = check_number("data.bands", bands, 2, integer=True)
        self.fit_iters = check_number("eval.fit_iters", fit_iters, 0, integer=True)
        if not isinstance(intervals, IntervalSettings):
            raise ValueError(f"intervals must be IntervalSettings, got {type(intervals).__name__}")
        self.name, self.protocol, self.holdout = str(name), protocol, holdout
        self.sensor_gp = None if sensor_gp is None else str(sensor_gp)
        self.fill_rows = bool(fill_rows)
        self.figures, self.figure_densifier = bool(figures), figure_densifier
        self.intervals = intervals

    def densifiers(self, parts: EvalParts) -> dict:
        """The densifiers of the run: ``densifiers`` (or ``densifier``), the sensor's GP beside them,
        each fill-mean GP's fill with ``fill_rows``."""
        densifiers = parts.densifiers()
        if self.sensor_gp and not parts.densifier_chosen and self.sensor_gp not in densifiers:
            densifiers[self.sensor_gp] = parts.need("densifier")(self.sensor_gp)
        if self.fill_rows:  # each fill-mean GP's mean alone: what the GP adds to it
            for name, module in list(densifiers.items()):
                if fill_prior(module) is not None:
                    densifiers[f"{name}:fill"] = fill_prior(module)
        return densifiers

    def run(self, parts: EvalParts, out_dir: Path, log: Log) -> dict:
        frames, holdout = holdout_frames(parts.need("source")(), self.holdout, self.bands)
        if not frames:
            raise ValueError(f"{self.name}: no frames to evaluate")
        log(f"{self.name}: {len(frames)} frames read; hold-out by {holdout} (data.holdout={self.holdout})")
        densifiers = self.densifiers(parts)
        iv = self.intervals.for_run(len(frames), self.name, log, densifiers)
        scored: dict = {}
        rows = evaluate_holdout(frames, densifiers, self.protocol, self.name, iv, scored, self.fit_iters)
        p = self.protocol
        # the intervals file's and the figure's keep-every split (every other ring under leave-one-out)
        keep_every, offset = (p.keep_every, p.offset) if isinstance(p, KeepEvery | Blocks) else (2, 0)
        loo_rings = list(p.rings) if isinstance(p, LeaveOneOut) and p.rings is not None else None
        meta = dict(dataset=self.name, protocol=p.kind, keep_every=keep_every, ring_offset=offset, holdout=holdout)
        frame_names = [f.name for f in frames]
        save_fitted(out_dir / "intervals.json", scored, iv.range_power, **meta, loo_rings=loo_rings, frames=frame_names)
        if self.figures and holdout != "blocks":
            gp = self.sensor_gp
            name = self.figure_densifier or (gp if gp in densifiers else next(iter(densifiers)))
            for f in frames:
                fig_real(out_dir / "figures" / f"real_{f.name}.png", f, densifiers[name], keep_every, offset)
        md = self.markdown(rows, holdout, iv, log.elapsed)
        write_results(out_dir, rows, md)
        print(md)
        return {"rows": rows, "runtime_s": log.elapsed, "out_dir": str(out_dir)}

    def markdown(self, rows, holdout: str, iv: RunIntervals, runtime: float) -> str:
        unit = {"rings": "ring", "elevation_bands": "elevation band", "blocks": "block"}[holdout]
        md = f"# fusionnet evaluation: {self.name}, hold-out by {holdout} ({self.protocol.describe(unit)})\n\n"
        md += markdown_table(rows, HOLDOUT_COLUMNS)
        md += interval_notes(rows, iv.calibration, iv.sectors, iv.fixed is not None)
        spread = coverage_spread(rows)
        if spread:
            md += "\n\n## Per-frame coverage (spread over frames; in_band: share of frames with ±2σ in 0.90-0.98)\n\n"
            md += markdown_table(spread, SPREAD_COLUMNS)
        md += "\n\n## RMSE (m) by range of the held-out return\n\n" + markdown_table(
            [r for r in rows if r.get("intervals", "model") == "model"], RANGE_COLUMNS
        )
        failed = [r for r in rows if "error" in r]
        if failed:
            md += "\n\n## Failed\n\n" + markdown_table(failed, ("frame", "method", "error"))
        return md + f"\n\nRuntime {runtime:.0f} s.\n"
