"""The six-scenario evaluation (paper Table 1 and more): every free-space method on every test frame,
scored per scenario and region, plus depth / uncertainty metrics of every densifier."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import torch

from fusionnet.checks import check_flag, check_number
from fusionnet.data.sim.scenarios import SCENARIOS
from fusionnet.densify.cache import DensifiedCache
from fusionnet.eval.context import FrameContext, SequenceState
from fusionnet.eval.online_methods import OnlineMethod, ProbabilisticFusion
from fusionnet.eval.regions import REGIONS, region_masks
from fusionnet.eval.report import scenario_markdown
from fusionnet.eval.scoring import ConfusionTable, CurveTable, FrameHazards, HazardTable
from fusionnet.eval.tasks.common import Log, write_results
from fusionnet.eval.tasks.motion import motion_spread
from fusionnet.geometry.lidar import LidarModel, blind_spot_range
from fusionnet.metrics.depth import depth_errors, uncertainty_metrics
from fusionnet.progress import track
from fusionnet.train.detectors import Detectors
from fusionnet.viz.figures import fig9, fig10, fig11

if TYPE_CHECKING:
    from fusionnet.eval.parts import EvalParts


def ordered(names: list[str]) -> list[str]:
    """Row order: first appearance, with each ``<m>-uncertain`` right after ``<m>``.

    Example:
        >>> ordered(["depth:a", "depth:b", "depth:a-uncertain", "image"])
        ['depth:a', 'depth:a-uncertain', 'depth:b', 'image']
    """
    base = [n for n in names if not (n.endswith("-uncertain") and n[: -len("-uncertain")] in names)]
    out = []
    for n in base:
        out.append(n)
        if f"{n}-uncertain" in names:
            out.append(f"{n}-uncertain")
    return out


@dataclass(frozen=True)
class Figures:
    """Which figures the scenario evaluation draws (``eval.figures``, ``eval.figure_densifier``,
    ``eval.figure_methods``): Figs. 9-11 per scenario when ``enabled``; ``densifier``: Fig. 9's (None:
    the first evaluated); ``methods``: Fig. 11's panels (the first row of each method)."""

    enabled: bool = True
    densifier: str | None = None
    methods: tuple[str, ...] = ()

    def __post_init__(self):
        check_flag("eval.figures", self.enabled)
        if self.densifier is not None:
            object.__setattr__(self, "densifier", str(self.densifier))
        if isinstance(self.methods, str):
            raise ValueError(f"eval.figure_methods must be a list of method names, got {self.methods!r}")
        object.__setattr__(self, "methods", tuple(str(m) for m in self.methods))


class ScenarioEvaluation:
    """``fusionnet-eval`` on the built-in scenarios (``data=all`` or ``data=scenario<k>``): every
    method on every test frame of ``scenarios``, scored per region, plus every densifier's depth and
    uncertainty metrics. Built from ``configs/data/all.yaml``'s ``task`` node; the settings are
    checked here, before anything is rendered or trained.

    Args:
        scenarios: the scored scenarios (1-6). test_seed: their test rendering.
        regions: the regions scored (:func:`fusionnet.eval.regions.region_masks`).
        max_depth: depth metrics on pixels with ground truth below this (m).
        figures: the figures drawn (:class:`Figures`).
        motion: the LiDAR accumulation spread table on ``motion_scenario``.
        cache_densified: densifiers whose outputs are kept in ``cache_dir`` across runs.
    """

    def __init__(
        self,
        *,
        scenarios: Sequence[int],
        test_seed: int,
        regions: Sequence[str],
        max_depth: float,
        figures: Figures,
        motion: bool,
        motion_scenario: int,
        cache_densified: Sequence[str],
        cache_dir: str,
    ):
        top = max(SCENARIOS)
        scenarios = [check_number(f"data.scenarios[{k}]", s, 1, top, integer=True) for k, s in enumerate(scenarios)]
        if not scenarios:
            raise ValueError("data.scenarios is empty: name at least one scenario (1-6)")
        unknown = [r for r in regions if r not in REGIONS]
        if unknown or not regions:
            raise ValueError(f"eval.regions: unknown {unknown} (choose from {list(REGIONS)})")
        self.scenarios, self.regions = scenarios, [str(r) for r in regions]
        self.test_seed = check_number("data.test_seed", test_seed, 0, integer=True)
        self.max_depth = check_number("eval.max_depth", max_depth, 0.0, above=True)
        if not isinstance(figures, Figures):
            raise ValueError(f"figures must be Figures, got {type(figures).__name__}")
        self.figures, self.motion = figures, check_flag("eval.motion", motion)
        self.motion_scenario = check_number("eval.motion_scenario", motion_scenario, 1, max(SCENARIOS), integer=True)
        self.cache_densified, self.cache_dir = [str(n) for n in cache_densified or []], str(cache_dir)

    def run(self, parts: EvalParts, out_dir: Path, log: Log) -> dict:
        scenes = parts.need("scenes")()
        scenes.prepare_data()
        log(
            f"scenarios {self.scenarios} ready ({scenes.width}x{scenes.height}, {scenes.frames} frames each, "
            f"train seed {scenes.train_seed}, test seed {self.test_seed})"
        )
        methods = parts.methods()
        needs = any(m.needs_detectors for m in methods.values())
        detectors = parts.detectors(log) if needs else Detectors()
        densifiers = parts.densifiers()
        extra = {}
        if detectors.heads and detectors.head_densifier not in densifiers:
            extra[detectors.head_densifier] = parts.need("head_densifier")()
        online = [m for m in methods.values() if isinstance(m, OnlineMethod)]
        for m in online:
            if isinstance(m, ProbabilisticFusion):
                if m.densifier not in densifiers and m.densifier not in extra:
                    extra[m.densifier] = parts.need("densifier")(m.densifier)
                m.models = parts.need("fusion")(scenes, m, log)
        table, hazards, depth_acc = ConfusionTable(), HazardTable(), cast(dict[int, list[dict]], {})
        curves = CurveTable()
        failures: dict[str, str] = {}
        cache = DensifiedCache(self.cache_dir, self.cache_densified) if self.cache_densified else None
        if cache is not None:
            keep = self.cache_densified
            log(f"outputs of {keep} reused from / kept in {cache.root} (keyed by code, settings and input)")
        timings: dict[tuple[str, str], list[float]] = {}
        for s in self.scenarios:
            frames = scenes.scenario_frames(s, self.test_seed)
            seq = SequenceState(scenes.sweeps(s, self.test_seed) if online else [])
            fig_k = figure_frame(frames, scenes.lidar) if self.figures.enabled else -1
            for k, f in enumerate(track(frames, f"evaluate scenario {s}")):
                ctx = FrameContext(f, densifiers, detectors, extra, cache=cache, sequence=seq)
                live = {n: m for n, m in methods.items() if n not in failures}
                masks = score_frame(ctx, live, (table, hazards), s, self.regions, scenes.lidar, failures, log)
                for row, p in ctx.probabilities.items():
                    for group in (f"scenario{s}", "all"):
                        curves.update((group, row), p, f.gt_free)
                depth_acc.setdefault(s, []).append(depth_scores(ctx, self.max_depth))
                for stage, ms in ctx.timings.items():
                    timings.setdefault((f"scenario{s}", stage), []).append(ms)
                if k == fig_k:
                    fig = self.figures
                    write_figures(out_dir / "figures", s, ctx, masks, fig.densifier, list(fig.methods))
            log(f"scenario {s}: {len(frames)} test frames scored")
        rows = table_rows((table, hazards), [f"scenario{s}" for s in self.scenarios], self.regions)
        for r in rows:
            if r["region"] == "image":
                r.update(curves.max_f((r["scenario"], r["method"])))
        rows = [r for r in rows if table.owner.get(r["method"]) not in failures]
        depth_rows = depth_table(depth_acc) + stage_rows(timings)
        motion = motion_spread(self.motion_scenario, self.test_seed) if self.motion else []
        runtime = log.elapsed
        about = {"scenarios": self.scenarios, "width": scenes.width, "height": scenes.height, "frames": scenes.frames,
                 "test_seed": self.test_seed, "train_seed": scenes.train_seed, "max_depth": self.max_depth}  # fmt: skip
        md = scenario_markdown(rows, depth_rows, motion, runtime, about)
        full = {"rows": rows, "depth_rows": depth_rows, "motion": motion, "runtime_s": runtime, "failures": failures}
        if failures:
            md += "\n## Failed methods (no rows)\n\n" + "\n".join(f"* {n}: {e}" for n, e in failures.items()) + "\n"
        write_results(out_dir, rows, md, {**full, "config": parts.config})
        print(md)
        return {**full, "out_dir": str(out_dir)}


def score_frame(
    ctx: FrameContext, methods: dict, tables, scenario, regions, lidar: LidarModel, failures=None, log=print
) -> dict:
    """Every method's masks on one frame, added to the confusion and hazard tables under
    ``(scenario<k>, row, region)`` (regions of ``lidar``, the LiDAR that scanned the frame); returns
    ``{method config name: {row: mask}}``. A method that raises is recorded in ``failures``
    (name -> message) and logged; the others go on."""
    f = ctx.frame
    table, hazards = tables
    region = region_masks(f, lidar, regions)
    # per region, once per frame: its pixels, their ground truth and the hazards' pixels
    flat = {r: torch.nonzero(m.reshape(-1)).squeeze(1) for r, m in region.items()}
    gt = {r: f.gt_free.reshape(-1)[idx] for r, idx in flat.items()}
    haz = FrameHazards(f.gt_instance, region) if f.gt_instance is not None else None
    out = {}
    for mname, method in methods.items():
        try:
            out[mname] = method.masks(ctx)
        except Exception as e:
            if failures is None:
                raise
            failures[mname] = f"{type(e).__name__}: {e}"
            log(f"method {mname} failed on {f.name} and is left out: {failures[mname]}")
            continue
        for row, mask in out[mname].items():
            table.owner[row] = mname
            mflat = mask.reshape(-1)
            for rname, idx in flat.items():
                key = (f"scenario{scenario}", row, rname)
                table.update(key, mflat[idx], gt[rname])
                if haz is not None:
                    hazards.add(key, *haz.counts(rname, mask))
                    hazards.add_pixels(key, *haz.free_pixels(rname, mask))
    return out


def stage_rows(timings: dict) -> list[dict]:
    """Per (scenario, online stage): the median ms per frame (the depth table's ms column)."""
    return [{"scenario": sc, "method": stage, "ms": float(np.median(v))} for (sc, stage), v in timings.items()]


def figure_frame(frames, lidar: LidarModel) -> int:
    """The frame of the figures: the first with a hazard inside ``lidar``'s blind spot (else the middle)."""
    for k, f in enumerate(frames):
        if f.gt_instance is not None and f.gt_instance.any():
            blind = region_masks(f, lidar, ("blind_spot",))["blind_spot"]
            if int((f.gt_instance[blind] > 0).sum()) >= 10:
                return k
    return len(frames) // 2


def depth_scores(ctx: FrameContext, max_depth: float) -> dict:
    """Depth and uncertainty metrics of every evaluated densifier against the frame's ground truth."""
    f = ctx.frame
    m = (f.gt_range > 0) & (f.gt_range < max_depth)
    out: dict[str, dict] = {}
    for name in ctx.densifiers:
        try:
            dn = ctx.densified(name)
        except Exception as err:  # a row says on how many frames it failed (a method using it says why)
            out[name] = {"error": f"{type(err).__name__}: {err}"}
            continue
        e = depth_errors(dn.depth, f.gt_range, m)
        u = uncertainty_metrics(dn.depth, dn.variance, f.gt_range, m) if dn.variance is not None else {}
        out[name] = {**e, **u, "ms": dn.ms}
    return out


def table_rows(tables, groups: list[str], regions: list[str]) -> list[dict]:
    """One row per (region, scenario, method), then the pooled ``scenario: "all"`` rows per region:
    confusion scores plus ``hazards`` and ``hazard_recall``."""
    table, hazards = tables
    methods = ordered(list(dict.fromkeys(k[1] for k in table.keys())))
    rows = []
    for region in regions:
        for g in [*groups, "all"]:
            for m in methods:
                keys = [(x, m, region) for x in (groups if g == "all" else [g])]
                rows.append(
                    {"scenario": g, "method": m, "region": region, **table.scores(*keys), **hazards.scores(*keys)}
                )
    return rows


def depth_table(acc: dict) -> list[dict]:
    """Per (scenario, densifier): frame means of the depth metrics and the median time (ms) over the
    frames it densified; ``failed_frames`` counts the others (with the first ``error``), and a
    densifier that failed on every frame of a scenario has a row with its error alone."""
    rows = []
    for s, frames in acc.items():
        for name in dict.fromkeys(n for fr in frames for n in fr):
            vals = [fr[name] for fr in frames if name in fr]
            ok = [v for v in vals if "error" not in v]
            row: dict[str, Any] = {"scenario": f"scenario{s}", "method": f"depth:{name}"}
            if ok:
                keys = [k for k in ok[0] if k not in ("n", "ms")]
                row.update({k: float(np.nanmean([v[k] for v in ok])) for k in keys})
                row["ms"] = float(np.median([v["ms"] for v in ok]))
            failed = [v["error"] for v in vals if "error" in v]
            if failed:
                row.update(failed_frames=len(failed), error=failed[0])
            rows.append(row)
    return rows


def write_figures(
    folder: Path, scenario, ctx: FrameContext, masks: dict, densifier: str | None, methods: Sequence[str]
) -> None:
    """Figs. 9-11 of the paper for one frame: LiDAR/depth/std (of ``densifier``, else the first), the
    grids, free space per method of ``methods``."""
    f = ctx.frame
    name = densifier or next(iter(ctx.densifiers))
    dn = ctx.densified(name)
    fig9(folder / f"fig9_scenario{scenario}.png", f, dn.depth, dn.variance, name)
    grids = {t: ctx.grids[k] for k, t in FIG10_GRIDS.items() if k in ctx.grids}
    if grids:
        fig10(folder / f"fig10_scenario{scenario}.png", grids, ctx.grid_spec, blind_spot_range(f.h_l))
    panels = {"ground truth": f.gt_free}
    for mname in methods:
        rows = masks.get(mname) or {}
        pick = f"depth:{name}" if f"depth:{name}" in rows else next(iter(rows), None)
        if pick is not None:
            panels[pick] = rows[pick]
    fig11(folder / f"fig11_scenario{scenario}.png", f.rgb, panels)


FIG10_GRIDS = {
    "lidar": "LiDAR",
    "image": "image",
    "fusion:conservative": "conservative",
    "fusion:uncertainty": "uncertainty-aware",
}
