"""Fit a GP densifier config per sensor, honestly, on the *input* rings of the beam hold-out only
(the scored rings never reach the fit). Two objectives (:class:`FitSettings`):

* ``ml2``: type-II ML of the kernel and noise on the input rings' pixels, then the intervals
  calibrated on a hold-out inside them (every other input ring predicts the rest), the base's
  ``spread`` kept.
* ``scored``: the grid scored on the frames' *scored* rings, as the evaluation scores them (the
  frames given are then the development set: choose on shipped frames, test on recordings outside
  the repository), with a leave-one-frame-out check of how optimistic that choice is (each frame's
  RMSE under the setting chosen on the other frames, against the setting chosen on all).
* ``holdout``: a grid search scored by pooled RMSE on the *scale-matched* inner hold-out (every other
  input ring predicts the rest at half the rows, so the gaps are as many pixels as in the scored
  protocol: :func:`~fusionnet.eval.holdout.inner.scale_matched_split`; leave-one-out inside the
  read rings for a leave-one-out data set), then the intervals calibrated on the same splits.

Both calibrate with :func:`~fusionnet.eval.holdout.inner.calibrate_intervals` (±1σ coverage
0.683). :func:`fit_gp` returns a :class:`FittedConfig`, whose :meth:`~FittedConfig.yaml` is the
densifier config to write (``defaults: [<base>, _self_]`` plus the fitted settings); ``fusionnet-fit``
(:mod:`fusionnet.cli.fit`) is the command.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import torch
from omegaconf import OmegaConf

from fusionnet.data.holdout import HoldoutProtocol, KeepEvery, LeaveOneOut
from fusionnet.eval.holdout.inner import (
    InnerSplit,
    calibrate_intervals,
    fit_on_inputs,
    grid_search,
    leave_one_out_splits,
    masked_split,
    scale_matched_split,
    split_rings,
    tied_with_best,
)
from fusionnet.geometry.projection import project_to_depth_map

OBJECTIVES = ("ml2", "holdout", "scored")
INNER_SPLITS = ("auto", "scale_matched", "leave_one_out")


@dataclass(frozen=True)
class FitSettings:
    """How to fit: ``objective`` (:data:`OBJECTIVES`), ``iters`` (ml2: optimiser steps), ``factor``
    (row merge factor of the inner split), ``inner`` (:data:`INNER_SPLITS`; ``auto``: leave-one-out
    for a leave-one-out data set, else scale-matched) and ``grid`` (holdout: dotted densifier setting
    -> values, every combination scored). Checked when built; hashable."""

    objective: str = "holdout"
    iters: int = 120
    factor: int = 2
    inner: str = "auto"
    grid: tuple[tuple[str, tuple[float, ...]], ...] = field(default=())

    def __post_init__(self):
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {self.objective!r}")
        if self.inner not in INNER_SPLITS:
            raise ValueError(f"inner must be one of {', '.join(INNER_SPLITS)}, got {self.inner!r}")
        for name in ("iters", "factor"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        grid = []
        for key, vals in dict(self.grid).items():
            vals = (vals,) if isinstance(vals, int | float) else tuple(vals)
            if not vals or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in vals):
                raise ValueError(f"grid.{key}: values must be a non-empty list of numbers, got {list(vals)!r}")
            grid.append((str(key), tuple(float(v) for v in vals)))
        object.__setattr__(self, "grid", tuple(grid))

    @classmethod
    def from_mapping(cls, node: Mapping) -> FitSettings:
        """From a mapping with ``objective``, ``iters``, ``factor``, ``inner`` and a nested ``grid``
        (``grid.kernel.k_p: [16, 64]`` is the setting ``kernel.k_p``)."""
        grid = node.get("grid") or {}
        if not isinstance(grid, Mapping):
            raise ValueError(f"grid must map densifier settings to lists of values, got {grid!r}")
        return cls(node["objective"], node["iters"], node["factor"], node["inner"], tuple(_dotted(grid).items()))

    def inner_kind(self, protocol: HoldoutProtocol) -> str:
        if self.inner != "auto":
            return self.inner
        return "leave_one_out" if isinstance(protocol, LeaveOneOut) else "scale_matched"


def _dotted(tree: Mapping, prefix: str = "") -> dict:
    """``{"kernel": {"k_p": [16]}}`` -> ``{"kernel.k_p": [16]}`` (lists are leaves)."""
    out: dict = {}
    for k, v in tree.items():
        if isinstance(v, Mapping):
            out.update(_dotted(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


@dataclass
class FittedConfig:
    """A fitted densifier config: ``base`` (the config it inherits), the fitted ``settings`` (dotted
    key -> value; None writes ``null``), the ``header`` comment lines and the JSON ``report``."""

    base: str
    settings: dict[str, float | None]
    header: list[str]
    report: dict

    def yaml(self) -> str:
        """The config text: the header as comments, ``defaults: [<base>, _self_]``, the settings
        nested by their dots (floats to 6 significant digits)."""
        tree = OmegaConf.create({"defaults": [self.base, "_self_"]})
        for key, val in self.settings.items():
            OmegaConf.update(tree, key, None if val is None else _short(val), force_add=True)
        return "".join(f"# {line}\n" for line in self.header) + OmegaConf.to_yaml(tree)


def _short(v: float) -> float | int:
    f = float(format(float(v), ".6g"))
    return int(f) if f.is_integer() and abs(f) < 1e15 else f


def fit_rings(protocol: HoldoutProtocol) -> int:
    """``k``: the fit reads only the rings ``ring % k == 0`` (the input rings of a keep-every protocol;
    under leave-one-out, the sub-sensor of every other ring, whose others stay a clean hold-out)."""
    if isinstance(protocol, LeaveOneOut):
        return 2
    if isinstance(protocol, KeepEvery) and protocol.offset == 0:
        return protocol.keep_every
    if isinstance(protocol, KeepEvery):
        raise ValueError("a fit reads the input rings ring % keep_every == 0: data.ring_offset must be 0")
    raise ValueError(f"a GP is fitted on held-out rings, not under {protocol!r} "
                     "(use data.holdout=elevation_bands for a LiDAR without rings)")  # fmt: skip


def inner_splits(
    frames: Sequence, keep_every: int, protocol: HoldoutProtocol, settings: FitSettings
) -> list[InnerSplit]:
    """The hold-out inside the rings the fit may read (``ring % keep_every == 0``)."""
    if settings.inner_kind(protocol) == "leave_one_out":
        return [s for f in frames for s in leave_one_out_splits(f, keep_every, settings.factor)]
    return [scale_matched_split(f, keep_every, settings.factor) for f in frames]


def split_name(settings: FitSettings, protocol: HoldoutProtocol, k: int) -> str:
    if settings.inner_kind(protocol) == "leave_one_out":
        return f"leave-one-out inside the rings ring % {k} == 0 (rows merged x{settings.factor})"
    return f"scale-matched hold-out inside the input rings (1 in {k})"


def honesty(protocol: HoldoutProtocol, k: int) -> str:
    """What the fit read, for the config's header: only rings ``ring % k == 0``. Under the keep-every
    protocol those are the input and the scored rings never reach the fit; under leave-one-out
    every ring is scored in turn, so only the others are a clean hold-out."""
    if isinstance(protocol, LeaveOneOut):
        return (
            f"Only rings ring % {k} == 0 were read; leave-one-out scores every ring, so the clean hold-out "
            f"is the rings with ring % {k} != 0 (data.loo_rings)."
        )
    return "The scored rings were never used."


def fit_gp(
    make: Callable[[dict], torch.nn.Module],
    base: str,
    frames: Sequence,
    protocol: HoldoutProtocol,
    settings: FitSettings,
    command: str = "",
) -> FittedConfig:
    """Fit ``base`` (``make(overrides)`` builds it with dotted settings changed) on ``frames`` under
    the data set's hold-out ``protocol`` (:class:`~fusionnet.data.holdout.KeepEvery`: its input rings
    ``ring % keep_every == 0`` are read; :class:`~fusionnet.data.holdout.LeaveOneOut`: the rings
    ``ring % 2 == 0``; :func:`fit_rings`). ``command`` goes into the header."""
    t0 = time.perf_counter()
    keep_every = fit_rings(protocol)
    if not frames:
        raise ValueError("no frame to fit on")
    fit = {"holdout": _fit_holdout, "ml2": _fit_ml2, "scored": _fit_scored}[settings.objective]
    fitted, header, report = fit(make, frames, protocol, keep_every, settings)
    header = [f"Fitted by: {command}" if command else f"Fitted from {base}", *header]
    report = {"base": base, "objective": settings.objective, "keep_every": keep_every,
              "frames": [f.name for f in frames], **report, "seconds": round(time.perf_counter() - t0, 1)}  # fmt: skip
    return FittedConfig(base, fitted, header, report)


def _calibrated(gp, splits: list[InnerSplit], spreads=None) -> tuple[dict, dict]:
    cal = calibrate_intervals(gp, splits) if spreads is None else calibrate_intervals(gp, splits, spreads)
    best = cal["best"]
    settings = {f"variance_factors.{key}": best[key] for key in ("spread", "scale", "prior_scale")}
    return settings, cal


def _grid_fit(make, splits: list[InnerSplit], settings: FitSettings) -> tuple[dict, list[dict], dict]:
    """The grid scored on ``splits`` and the best setting's intervals calibrated there: the fitted
    settings, the grid rows (best first) and the report (ties: settings the splits cannot tell apart)."""
    grid = {key: list(vals) for key, vals in settings.grid}
    if not grid:
        raise ValueError(f"the {settings.objective} objective needs a grid (grid.<setting>: [values])")
    best, rows = grid_search(make, grid, splits)
    ties = tied_with_best(rows)
    cal_settings, cal = _calibrated(make(best), splits)
    report = {"best": best, **{key: cal["best"][key] for key in ("scale", "spread", "prior_scale", "n_prior_targets")},
              "cov2": cal["best"]["cov2"], "calibration": cal["rows"], "best_rmse": rows[0]["rmse"],
              "n_tied_best": len(ties), "tied_differ_in": sorted(k for k in grid if len({r[k] for r in ties}) > 1),
              "grid_rows": rows}  # fmt: skip
    return {**best, **cal_settings}, rows, report


def _fit_holdout(make, frames, protocol, k, settings: FitSettings):
    fitted, rows, report = _grid_fit(make, inner_splits(frames, k, protocol, settings), settings)
    header = [
        f"Grid of {len(rows)} settings scored on the {split_name(settings, protocol, k)}",
        f"of {len(frames)} frames (pooled RMSE {rows[0]['rmse']:.3f} m); intervals calibrated there (±1σ 0.683,",
        f"±2σ {report['cov2']:.3f}: variance_factors.spread, variance_factors.scale). {honesty(protocol, k)}",
    ]
    return fitted, header, report


def leave_one_frame_out(rows: list[dict], splits: list[InnerSplit]) -> list[dict]:
    """For each split (a frame): the grid row chosen on the *other* splits (pooled RMSE from the rows'
    ``per_split``) and this split's RMSE under it, beside its RMSE under the row chosen on all."""
    n = [int((s.target > 0).sum()) for s in splits]

    def pooled(r: dict, skip: int) -> float:
        idx = [j for j in range(len(splits)) if j != skip and n[j]]
        den = sum(n[j] for j in idx)
        return math.sqrt(sum(r["per_split"][j] ** 2 * n[j] for j in idx) / den) if den else math.inf

    out = []
    for i, s in enumerate(splits):
        pick = min(rows, key=lambda r: pooled(r, i))
        out.append({"frame": s.name, "rmse_chosen_on_others": pick["per_split"][i],
                    "rmse_chosen_on_all": rows[0]["per_split"][i],
                    "chosen_on_others": {k: v for k, v in pick.items() if k not in ("rmse", "per_split")}})  # fmt: skip
    return out


def _fit_scored(make, frames, protocol, k, settings: FitSettings):
    if not isinstance(protocol, KeepEvery):
        raise ValueError("objective=scored needs the keep-every hold-out (it scores the rings ring % keep_every != 0)")
    splits = [s for f in frames if (s := masked_split(f, f.ring % k == 0, f.ring % k != 0, 1)) is not None]
    if not splits:
        raise ValueError("no frame has both input and scored rings")
    fitted, rows, report = _grid_fit(make, splits, settings)
    report["leave_one_frame_out"] = lofo = leave_one_frame_out(rows, splits) if len(splits) > 1 else []
    header = [
        f"Grid of {len(rows)} settings scored on the scored rings (ring % {k} != 0) of {len(frames)} frames,",
        f"as the evaluation scores them (pooled RMSE {rows[0]['rmse']:.3f} m): these frames are the development set;",
        "intervals calibrated on the same returns (in-sample: the evaluation's calibrated rows stay the check).",
    ]
    if lofo:
        a = sum(r["rmse_chosen_on_others"] for r in lofo) / len(lofo)
        b = sum(r["rmse_chosen_on_all"] for r in lofo) / len(lofo)
        header.append(f"Leave one frame out: mean RMSE {a:.3f} m chosen on the others vs {b:.3f} m chosen on all.")
    return fitted, header, report


def _fit_ml2(make, frames, protocol, k, settings: FitSettings):
    gp = make({})
    greys = [f.grey[None, None].double() for f in frames]
    inputs = [project_to_depth_map(f.points[f.ring % k == 0], f.camera, f.extrinsics)[None, None] for f in frames]
    hist = fit_on_inputs(gp, greys, inputs, iters=settings.iters)
    gp.float()
    splits = []
    for f in frames:
        a, b = split_rings(f.ring, k)
        if (s := masked_split(f, a, b, 1)) is not None:
            splits.append(s)
    if not splits:
        raise ValueError("no frame has both inner input and target rings to calibrate on")
    cal_settings, cal = _calibrated(gp, splits, spreads=(float(gp.variance_factors.spread),))
    ls, sv = gp.kernel.lengthscale.detach(), float(gp.kernel.outputscale)
    kern = {"kernel.k_p": float(ls[1] ** 2), "kernel.outputscale": sv}
    if ls.numel() > 2 and 2 in gp.kernel.features:
        kern["kernel.k_i"] = float(ls[2] ** 2)
    if getattr(gp.kernel, "ard", False):
        kern["kernel.k_p_rows"] = float(ls[0] ** 2)
    noise_std = math.sqrt(float(gp.noise_var))
    header = [
        f"ML-II on the input rings (1 in {k}) of {len(frames)} frames; intervals calibrated on a hold-out",
        f"inside them (every other input ring; ±2σ {cal['best']['cov2']:.3f}). {honesty(protocol, k)}",
    ]
    report = {"kernel": {key.split(".", 1)[1]: v for key, v in kern.items()}, "noise_std": noise_std,
              "scale": cal["best"]["scale"],
              "prior_scale": cal["best"]["prior_scale"],
              "lml_per_point": [hist[0], hist[-1]], "calibration": cal["rows"]}  # fmt: skip
    return {**kern, "likelihood.noise_std": noise_std, **cal_settings}, header, report


__all__ = ["FitSettings", "FittedConfig", "fit_gp", "fit_rings", "honesty", "inner_splits", "split_name"]
