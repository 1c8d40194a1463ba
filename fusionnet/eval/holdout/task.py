"""Beam hold-out on real LiDAR (``data=kitti_object|vlp16_sample|nuscenes|sequence``): every
densifier fills the image from the kept rings and is scored at the held-out rings' returns (no
dense ground truth needed). Methods without a variance report NaN for the uncertainty metrics."""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from fusionnet.data.frame import Frame
from fusionnet.data.holdout import HOLDOUTS, block_holdout, ring_holdout, ring_leave_one_out
from fusionnet.data.sources import holdout_frames
from fusionnet.densify.cache import predictive_noise
from fusionnet.densify.contract import Fittable, checked_output, fill_prior
from fusionnet.eval.holdout.calibration import input_reference_scale, range_scaled_sd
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


def _splits(frame: Frame, protocol: str, keep_every: int, offset: int, rings=None, block: int | None = None) -> list:
    if block is not None:  # data.holdout=blocks
        return [block_holdout(frame, block, keep_every, offset)]
    if protocol == "leave_one_out":
        return list(ring_leave_one_out(frame, rings))
    if protocol == "every":
        return [ring_holdout(frame, keep_every, offset)]
    raise ValueError(f"unknown hold-out protocol {protocol!r}; use 'every' or 'leave_one_out'")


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


def _reference(module, frame: Frame, keep_every: int, offset: int, range_power: float) -> float | None:
    """:func:`input_reference_scale` of the frame (its input rings only), None where it has no split."""
    try:
        return input_reference_scale(module, frame, keep_every, offset, range_power=range_power)
    except ValueError:
        return None


def _row(dataset: str, frame: str, densifier: str, **extra) -> dict:
    """A hold-out row: what it is as fields (its densifier, intervals from the model) and ``extra``."""
    return {"dataset": dataset, "frame": frame, "method": f"depth:{densifier}", "densifier": densifier,
            "intervals": "model", **extra}  # fmt: skip


def evaluate_holdout(
    frames: Iterable[Frame],
    densifiers: dict[str, nn.Module],
    keep_every: int = 4,
    offset: int = 0,
    dataset: str = "",
    dtype: torch.dtype = torch.float32,
    noisy_variance: bool = True,
    fit_iters: int = 0,
    protocol: str = "every",
    loo_rings: list[int] | None = None,
    interval_calibration: str = "none",
    interval_sectors: int = 8,
    interval_block: int = 1,
    intervals: dict | None = None,
    scored: dict | None = None,
    interval_reference: bool = False,
    interval_range_power: float = 1.0,
    block: int | None = None,
) -> list[dict]:
    """One row per (frame, method): ``dataset, frame, method, mae, rmse, nll, cov1, cov2, ause, ms, n_points``.

    Args:
        frames: frames with a ``ring`` index. densifiers: name -> ``forward(grey, sparse) -> (depth, var)``.
        keep_every, offset: ring split (see :func:`fusionnet.data.holdout.ring_holdout`).
        protocol: ``every`` (keep every ``keep_every``-th ring) or ``leave_one_out`` (each ring in
            turn is held out, the others are the input; errors pooled over the rings).
        noisy_variance: score the predictive variance of a *measurement* (latent + ``sigma_n^2``).
        fit_iters: if > 0, fit a copy of each GP by type-II ML on the frame's *input* rings first.
        loo_rings: with ``leave_one_out``, hold out only these rings (None: all).
        interval_calibration, interval_sectors, interval_block, intervals: Student-t intervals fitted on
            other frames' or sectors' scored returns (``frame`` / ``sector`` / ``none``) or given
            (name -> intervals), see :mod:`fusionnet.eval.holdout.intervals`.
        scored: if given, filled with ``method -> [Scored, ...]`` (errors and variances of every
            scored return, one per frame; :class:`~fusionnet.eval.holdout.intervals.Scored`).
        interval_reference: under ``every``, each frame's input-only reference scale per method with a
            variance (:func:`~fusionnet.eval.holdout.calibration.input_reference_scale`; row column
            ``interval_reference``): the frame calibration then divides each frame's standardised
            errors by it (intervals adapt to a frame's difficulty; None where it cannot be had).
        interval_range_power: the calibrated rows' sd is the predictive sd times
            ``max(depth, 1 m) ^ power`` (:func:`~fusionnet.eval.holdout.calibration.range_scaled_sd`).
        block: hold out by image blocks of this many pixels instead of rings (``block_holdout``).
    """
    check_calibration(interval_calibration, interval_sectors)
    rows = []
    scored = {} if scored is None else scored
    for frame in track(frames, f"hold-out {dataset}"):
        splits = _splits(frame, protocol, keep_every, offset, loo_rings, block)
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
            row = _row(dataset, frame.name, name, protocol=protocol)
            sector = torch.cat(cols) * interval_sectors // frame.grey.shape[-1]
            entry = _score(row, preds, vars_, targets, times, sector, interval_range_power)
            if entry is not None:
                ref = None
                if interval_reference and protocol == "every":
                    ref = _reference(module, frame, keep_every, offset, interval_range_power)
                scored.setdefault(row["method"], []).append(entry._replace(reference=ref))
            rows.append(row)
        bar.close()
    if interval_calibration != "none":
        rows = with_calibrated_rows(rows, scored, interval_calibration, interval_sectors, interval_block)
    return with_fixed_rows(rows, scored, intervals) if intervals else rows


@dataclass(frozen=True)
class IntervalSettings:
    """How the hold-out calibrates intervals (``eval.interval_*``, ``eval.intervals_file``): checked
    when built. ``calibration``: frame | sector | none | auto (frame with 2 or more frames, else
    sector); ``range_power``: sd x max(depth, 1 m)^power before fitting."""

    calibration: str
    sectors: int
    block: int
    range_power: float
    adaptive: bool
    file: str | None

    def __post_init__(self):
        if self.calibration not in ("auto", *INTERVAL_CALIBRATIONS):
            raise ValueError(
                f"eval.interval_calibration must be one of {['auto', *INTERVAL_CALIBRATIONS]}, got {self.calibration!r}"
            )
        for key, v, low in (("interval_sectors", self.sectors, 2), ("interval_block", self.block, 1)):
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise ValueError(f"eval.{key} must be an integer >= {low}, got {v!r}")
        object.__setattr__(self, "range_power", check_range_power(self.range_power))
        if not isinstance(self.adaptive, bool):
            raise ValueError(f"eval.interval_adaptive must be true or false, got {self.adaptive!r}")

    def resolved(self, n_frames: int, name: str, log: Log) -> str:
        """The calibration for a set of ``n_frames`` frames (``auto`` and ``frame`` on one frame resolved)."""
        if self.calibration == "auto":  # other frames where there are some, else other parts of the image
            return "frame" if n_frames > 1 else "sector"
        if self.calibration == "frame" and n_frames < 2:
            log(f"{name}: one frame, no other frame to calibrate intervals on (eval.interval_calibration=sector)")
            return "none"
        return self.calibration


class HoldoutEvaluation:
    """``fusionnet-eval data=<real set>``: the beam hold-out table (+ one figure per frame).

    Built from ``configs/task/holdout.yaml`` (every setting named there, from the data and eval
    configs) and checked here, before a frame is read: ``name`` of the set, the protocol
    (``keep_every``, ``protocol``, ``holdout``, ``ring_offset``, ``loo_rings``, ``block``), the
    sensor's fitted GP run beside the densifiers (``sensor_gp``), ``fit_iters``, ``fill_rows``,
    ``figures`` / ``figure_densifier`` and the :class:`IntervalSettings`. :meth:`run` reads only the
    frames and the densifiers from the configuration.
    """

    def __init__(
        self,
        *,
        name: str,
        keep_every: int,
        protocol: str,
        holdout: str,
        ring_offset: int,
        loo_rings,
        block: int,
        bands: int,
        sensor_gp: str | None,
        fit_iters: int,
        fill_rows: bool,
        figures: bool,
        figure_densifier: str | None,
        intervals: IntervalSettings,
    ):
        if protocol not in ("every", "leave_one_out"):
            raise ValueError(f"unknown hold-out protocol {protocol!r}; use 'every' or 'leave_one_out'")
        if holdout not in HOLDOUTS:
            raise ValueError(f"data.holdout must be one of {list(HOLDOUTS)}, got {holdout!r}")
        if isinstance(keep_every, bool) or not isinstance(keep_every, int) or keep_every < 2:
            raise ValueError(f"data.keep_every must be an integer >= 2, got {keep_every!r}")
        if isinstance(block, bool) or not isinstance(block, int) or block < 1:
            raise ValueError(f"data.block must be an integer >= 1, got {block!r}")
        if isinstance(bands, bool) or not isinstance(bands, int) or bands < 2:
            raise ValueError(f"data.bands must be an integer >= 2, got {bands!r}")
        if holdout == "blocks" and protocol != "every":
            raise ValueError(f"data.holdout=blocks takes the keep-every protocol, not data.protocol={protocol!r}")
        if isinstance(fit_iters, bool) or not isinstance(fit_iters, int) or fit_iters < 0:
            raise ValueError(f"eval.fit_iters must be an integer >= 0, got {fit_iters!r}")
        if not isinstance(intervals, IntervalSettings):
            raise ValueError(f"intervals must be IntervalSettings, got {type(intervals).__name__}")
        self.name, self.keep_every, self.protocol, self.holdout = str(name), keep_every, protocol, holdout
        self.offset, self.loo_rings = _ring_settings(ring_offset, loo_rings, protocol, keep_every)
        self.block = block if holdout == "blocks" else None
        self.bands = bands
        self.sensor_gp = None if sensor_gp is None else str(sensor_gp)
        self.fit_iters, self.fill_rows = fit_iters, bool(fill_rows)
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
        block = self.block  # set only with data.holdout=blocks
        iv = self.intervals
        calibration = iv.resolved(len(frames), self.name, log)
        fixed, power = fixed_intervals(iv.file, iv.range_power, densifiers)
        scored: dict = {}
        rows = evaluate_holdout(
            frames, densifiers, self.keep_every, self.offset, self.name, fit_iters=self.fit_iters,
            protocol=self.protocol, loo_rings=self.loo_rings, interval_calibration=calibration,
            interval_sectors=iv.sectors, interval_block=iv.block, intervals=fixed, scored=scored,
            interval_reference=iv.adaptive, interval_range_power=power, block=block,
        )  # fmt: skip
        meta = dict(dataset=self.name, protocol=self.protocol, keep_every=self.keep_every, ring_offset=self.offset,
                    holdout=holdout)  # fmt: skip
        frame_names = [f.name for f in frames]
        save_fitted(out_dir / "intervals.json", scored, power, **meta, loo_rings=self.loo_rings, frames=frame_names)
        if self.figures and holdout != "blocks":
            gp = self.sensor_gp
            name = self.figure_densifier or (gp if gp in densifiers else next(iter(densifiers)))
            for f in frames:
                fig_real(out_dir / "figures" / f"real_{f.name}.png", f, densifiers[name], self.keep_every, self.offset)
        md = self.markdown(rows, holdout, block, calibration, fixed is not None, log.elapsed)
        write_results(out_dir, rows, md)
        print(md)
        return {"rows": rows, "runtime_s": log.elapsed, "out_dir": str(out_dir)}

    def markdown(self, rows, holdout: str, block, calibration: str, fixed: bool, runtime: float) -> str:
        unit = {"rings": "ring", "elevation_bands": "elevation band", "blocks": f"{block}-pixel block"}[holdout]
        k = self.keep_every
        what = f"each {unit} held out in turn" if self.protocol == "leave_one_out" else f"1 {unit} in {k} as input"
        if self.protocol == "leave_one_out" and self.loo_rings is not None:
            what = f"rings {self.loo_rings} held out in turn"
        if self.protocol != "leave_one_out" and self.offset:
            what += f", rings {self.offset} mod {k}"
        md = f"# fusionnet evaluation: {self.name}, hold-out by {holdout} ({what})\n\n"
        md += markdown_table(rows, HOLDOUT_COLUMNS)
        md += interval_notes(rows, calibration, self.intervals.sectors, fixed)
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


def _ring_settings(offset, loo_rings, protocol: str, keep_every: int) -> tuple[int, list[int] | None]:
    """``data.ring_offset`` and ``data.loo_rings``, checked against the protocol."""
    if isinstance(offset, bool) or not isinstance(offset, int):
        raise ValueError(f"data.ring_offset must be an integer, got {offset!r}")
    if protocol == "every" and not 0 <= offset < keep_every:
        raise ValueError(f"data.ring_offset must lie in [0, keep_every = {keep_every}), got {offset}")
    if protocol != "every" and offset:
        raise ValueError(
            f"data.ring_offset applies to the keep-every protocol, not {protocol!r} (every ring is held out)"
        )
    if loo_rings is not None:
        if protocol != "leave_one_out":
            raise ValueError(f"data.loo_rings applies to the leave_one_out protocol, not {protocol!r}")
        if (
            isinstance(loo_rings, str)
            or not isinstance(loo_rings, Sequence)
            or not all(isinstance(r, int) and not isinstance(r, bool) for r in loo_rings)
        ):
            raise ValueError(f"data.loo_rings must be a list of ring indices, e.g. [1,3,5], got {loo_rings!r}")
        loo_rings = list(loo_rings)
    return offset, loo_rings
