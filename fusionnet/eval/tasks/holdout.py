"""Beam hold-out on real LiDAR (``data=kitti_object|vlp16_sample|nuscenes|sequence``): every
densifier fills the image from the kept rings and is scored at the held-out rings' returns (no
dense ground truth needed). Methods without a variance report NaN for the uncertainty metrics."""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig
from torch import nn
from tqdm import tqdm

from fusionnet.config import densifier_config
from fusionnet.data.frame import Frame
from fusionnet.data.holdout import block_holdout, ring_holdout, ring_leave_one_out
from fusionnet.data.sources import holdout_frames
from fusionnet.densify.cache import predictive_noise
from fusionnet.densify.calibration import input_reference_scale, range_scaled_sd
from fusionnet.densify.contract import Fittable, fill_prior
from fusionnet.eval.tables import SPREAD_COLUMNS, coverage_spread, markdown_table
from fusionnet.eval.tasks.calibrated import (
    SCAL,
    TCAL,
    XCAL,
    Scored,
    check_calibration,
    fixed_intervals,
    interval_notes,
    save_fitted,
    with_calibrated_rows,
    with_fixed_rows,
)
from fusionnet.eval.tasks.common import Log, build_densifiers, write_results
from fusionnet.metrics.depth import depth_errors, uncertainty_metrics
from fusionnet.viz.figures import fig_real

HOLDOUT_COLUMNS = ("frame", "method", "mae", "rmse", "nll", "cov1", "cov2", "ause", "ms", "n_points")
RANGE_COLUMNS = ("frame", "method", "rmse_0_20", "rmse_20_40", "rmse_40_inf", "n_0_20", "n_20_40", "n_40_inf")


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
            depth, var = module(grey, sparse)
            times.append((time.perf_counter() - t0) * 1e3)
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
            (name -> intervals), see :mod:`fusionnet.eval.tasks.calibrated`.
        scored: if given, filled with ``method -> [Scored, ...]`` (errors and variances of every
            scored return, one per frame; :class:`~fusionnet.eval.tasks.calibrated.Scored`).
        interval_reference: under ``every``, each frame's input-only reference scale per method with a
            variance (:func:`~fusionnet.densify.calibration.input_reference_scale`; row column
            ``interval_reference``): the frame calibration then divides each frame's standardised
            errors by it (intervals adapt to a frame's difficulty; None where it cannot be had).
        interval_range_power: the calibrated rows' sd is the predictive sd times
            ``max(depth, 1 m) ^ power`` (:func:`~fusionnet.densify.calibration.range_scaled_sd`).
        block: hold out by image blocks of this many pixels instead of rings (``block_holdout``).
    """
    check_calibration(interval_calibration, interval_sectors)
    rows = []
    scored = {} if scored is None else scored
    for frame in tqdm(frames, desc=dataset, unit="frame", leave=False, disable=None):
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
                rows.append({"dataset": dataset, "frame": frame.name, "method": f"depth:{name}", "error": msg})
                continue
            row = {"dataset": dataset, "frame": frame.name, "method": f"depth:{name}", "protocol": protocol}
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


class HoldoutEvaluation:
    """``fusionnet-eval data=<real set>``: the beam hold-out table (+ one figure per frame)."""

    def run(self, cfg: DictConfig, out_dir: Path, log: Log) -> dict:
        d = cfg.data
        frames, holdout = holdout_frames(d)
        if not frames:
            raise ValueError(f"{d.name}: no frames to evaluate")
        log(f"{d.name}: {len(frames)} frames read; hold-out by {holdout} (data.holdout={d.get('holdout', 'auto')})")
        densifiers = build_densifiers(cfg)
        extra = d.get("sensor_gp")  # the GP fitted for this sensor (fusionnet-fit), beside the list
        if extra and cfg.get("densifier") is None and str(extra) not in densifiers:
            densifiers[str(extra)] = instantiate(densifier_config(str(extra)))
        if cfg.eval.get("fill_rows"):  # each fill-mean GP's mean alone: what the GP adds to it
            for name, module in list(densifiers.items()):
                if fill_prior(module) is not None:
                    densifiers[f"{name}:fill"] = fill_prior(module)
        protocol = d.get("protocol", "every")
        block = int(d.get("block", 32)) if holdout == "blocks" else None
        if block is not None and protocol != "every":
            raise ValueError(f"data.holdout=blocks takes the keep-every protocol, not data.protocol={protocol!r}")
        offset, loo_rings = _ring_settings(d, protocol)
        calibration = str(cfg.eval.interval_calibration)
        if calibration == "auto":  # other frames where there are some, else other parts of the image
            calibration = "frame" if len(frames) > 1 else "sector"
        elif calibration == "frame" and len(frames) < 2:
            log(f"{d.name}: one frame, no other frame to calibrate intervals on (eval.interval_calibration=sector)")
            calibration = "none"
        fixed, power = fixed_intervals(cfg.eval, densifiers)
        scored: dict = {}
        rows = evaluate_holdout(
            frames, densifiers, d.keep_every, offset, d.name, fit_iters=cfg.eval.fit_iters, protocol=protocol,
            loo_rings=loo_rings, interval_calibration=calibration, interval_sectors=cfg.eval.get("interval_sectors", 8),
            interval_block=cfg.eval.get("interval_block", 1),
            intervals=fixed, scored=scored, interval_reference=bool(cfg.eval.get("interval_adaptive", True)),
            interval_range_power=power, block=block,
        )  # fmt: skip
        meta = dict(dataset=d.name, protocol=protocol, keep_every=d.get("keep_every"), ring_offset=offset,
                    holdout=holdout)  # fmt: skip
        save_fitted(
            out_dir / "intervals.json", scored, power, **meta, loo_rings=loo_rings, frames=[f.name for f in frames]
        )
        if cfg.eval.figures and holdout != "blocks":
            name = cfg.eval.figure_densifier or (str(extra) if extra in densifiers else next(iter(densifiers)))
            for f in frames:
                fig_real(out_dir / "figures" / f"real_{f.name}.png", f, densifiers[name], d.keep_every, offset)
        runtime = log.elapsed
        unit = {"rings": "ring", "elevation_bands": "elevation band", "blocks": f"{block}-pixel block"}[holdout]
        what = (
            f"each {unit} held out in turn" if protocol == "leave_one_out" else f"1 {unit} in {d.keep_every} as input"
        )
        if protocol == "leave_one_out" and loo_rings is not None:
            what = f"rings {loo_rings} held out in turn"
        if protocol != "leave_one_out" and offset:
            what += f", rings {offset} mod {d.keep_every}"
        md = f"# fusionnet evaluation: {d.name}, hold-out by {holdout} ({what})\n\n" + markdown_table(
            rows, HOLDOUT_COLUMNS
        )
        md += interval_notes(rows, calibration, cfg.eval.get("interval_sectors", 8), fixed is not None)
        spread = coverage_spread(rows)
        if spread:
            md += "\n\n## Per-frame coverage (spread over frames; in_band: share of frames with ±2σ in 0.90-0.98)\n\n"
            md += markdown_table(spread, SPREAD_COLUMNS)
        md += "\n\n## RMSE (m) by range of the held-out return\n\n" + markdown_table(
            [r for r in rows if not r.get("method", "").endswith((XCAL, SCAL, TCAL))], RANGE_COLUMNS
        )
        failed = [r for r in rows if "error" in r]
        if failed:
            md += "\n\n## Failed\n\n" + markdown_table(failed, ("frame", "method", "error"))
        md += f"\n\nRuntime {runtime:.0f} s.\n"
        write_results(out_dir, rows, md)
        print(md)
        return {"rows": rows, "runtime_s": runtime, "out_dir": str(out_dir)}


def _ring_settings(d: DictConfig, protocol: str) -> tuple[int, list[int] | None]:
    """``data.ring_offset`` and ``data.loo_rings``, checked against the protocol."""
    offset = d.get("ring_offset", 0)
    if isinstance(offset, bool) or not isinstance(offset, int):
        raise ValueError(f"data.ring_offset must be an integer, got {offset!r}")
    if protocol == "every" and not 0 <= offset < int(d.keep_every):
        raise ValueError(f"data.ring_offset must lie in [0, keep_every = {d.keep_every}), got {offset}")
    if protocol != "every" and offset:
        raise ValueError(
            f"data.ring_offset applies to the keep-every protocol, not {protocol!r} (every ring is held out)"
        )
    loo_rings = d.get("loo_rings")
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
