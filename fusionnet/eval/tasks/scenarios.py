"""The six-scenario evaluation (paper Table 1 and more): every free-space method on every test frame,
scored per scenario and region, plus depth / uncertainty metrics of every densifier."""

from __future__ import annotations

from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from fusionnet.config import compose_option
from fusionnet.data.simulate import SCENE_VERSION
from fusionnet.densify.cache import DensifiedCache, run_densifier
from fusionnet.eval.context import FrameContext, SequenceState
from fusionnet.eval.online_methods import OnlineMethod, ProbabilisticFusion
from fusionnet.eval.regions import region_masks
from fusionnet.eval.report import scenario_markdown
from fusionnet.eval.scoring import ConfusionTable, CurveTable, FrameHazards, HazardTable
from fusionnet.eval.tasks.common import Log, build_densifiers, build_methods, write_results
from fusionnet.eval.tasks.motion import motion_spread
from fusionnet.fsd.fusion_model import TERMS
from fusionnet.fsd.selfsup import FEATURES_VERSION
from fusionnet.geometry.lidar import VLP16
from fusionnet.metrics.depth import depth_errors, uncertainty_metrics
from fusionnet.train.detectors import NOT_TRAINING, Detectors, load_or_train_detectors
from fusionnet.train.fusion import fit_fusion, load_or_fit_fusion
from fusionnet.train.heads import head_densifier
from fusionnet.viz.figures import fig9, fig10, fig11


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


class ScenarioEvaluation:
    """``fusionnet-eval`` on the built-in scenarios (``data=all`` or ``data=scenario<k>``)."""

    def run(self, cfg: DictConfig, out_dir: Path, log: Log) -> dict:
        d = cfg.data
        dm = instantiate(d.datamodule)
        dm.prepare_data()
        log(
            f"scenarios {list(d.scenarios)} ready ({d.width}x{d.height}, {d.frames} frames each, "
            f"train seed {d.train_seed}, test seed {d.test_seed})"
        )
        methods = build_methods(cfg)
        needs = any(m.needs_detectors for m in methods.values())
        detectors = load_or_train_detectors(cfg, log) if needs else Detectors()
        densifiers = build_densifiers(cfg)
        extra = {}
        if detectors.heads and detectors.head_densifier not in densifiers:
            extra[detectors.head_densifier] = head_densifier(cfg)
        online = [m for m in methods.values() if isinstance(m, OnlineMethod)]
        for m in online:
            if isinstance(m, ProbabilisticFusion):
                if m.densifier not in densifiers and m.densifier not in extra:
                    extra[m.densifier] = instantiate(compose_option("densifier", m.densifier))
                m.models = fusion_model(cfg, dm, m, log)
        table, hazards, depth_acc = ConfusionTable(), HazardTable(), cast(dict[int, list[dict]], {})
        curves = CurveTable()
        failures: dict[str, str] = {}
        keep = list(cfg.eval.get("cache_densified") or [])
        cache = DensifiedCache(cfg.eval.cache_dir, keep) if keep else None
        if cache is not None:
            log(f"outputs of {keep} reused from / kept in {cache.root} (keyed by code, settings and input)")
        timings: dict[tuple[str, str], list[float]] = {}
        for s in d.scenarios:
            frames = dm.scenario_frames(s, d.test_seed)
            seq = SequenceState(dm.sweeps(s, d.test_seed) if online else [])
            fig_k = figure_frame(frames) if cfg.eval.figures else -1
            for k, f in enumerate(tqdm(frames, desc=f"scenario {s}", unit="frame", leave=False, disable=None)):
                ctx = FrameContext(f, densifiers, detectors, extra, cache=cache, sequence=seq)
                live = {n: m for n, m in methods.items() if n not in failures}
                masks = score_frame(ctx, live, (table, hazards), s, list(cfg.eval.regions), failures, log)
                for row, p in ctx.probabilities.items():
                    for group in (f"scenario{s}", "all"):
                        curves.update((group, row), p, f.gt_free)
                depth_acc.setdefault(s, []).append(depth_scores(ctx, cfg.eval.max_depth))
                for stage, ms in ctx.timings.items():
                    timings.setdefault((f"scenario{s}", stage), []).append(ms)
                if k == fig_k:
                    write_figures(out_dir / "figures", s, ctx, masks, cfg)
            log(f"scenario {s}: {len(frames)} test frames scored")
        rows = table_rows((table, hazards), [f"scenario{s}" for s in d.scenarios], list(cfg.eval.regions))
        for r in rows:
            if r["region"] == "image":
                r.update(curves.max_f((r["scenario"], r["method"])))
        rows = [r for r in rows if table.owner.get(r["method"]) not in failures]
        depth_rows = depth_table(depth_acc) + stage_rows(timings)
        motion = motion_spread(cfg.eval.motion_scenario, d.test_seed) if cfg.eval.motion else []
        runtime = log.elapsed
        md = scenario_markdown(rows, depth_rows, motion, runtime, cfg)
        full = {"rows": rows, "depth_rows": depth_rows, "motion": motion, "runtime_s": runtime, "failures": failures}
        if failures:
            md += "\n## Failed methods (no rows)\n\n" + "\n".join(f"* {n}: {e}" for n, e in failures.items()) + "\n"
        write_results(out_dir, rows, md, {**full, "config": OmegaConf.to_container(cfg, resolve=False)})
        print(md)
        return {**full, "out_dir": str(out_dir)}


def score_frame(ctx: FrameContext, methods: dict, tables, scenario, regions, failures=None, log=print) -> dict:
    """Every method's masks on one frame, added to the confusion and hazard tables under
    ``(scenario<k>, row, region)``; returns ``{method config name: {row: mask}}``. A method that
    raises is recorded in ``failures`` (name -> message) and logged; the others go on."""
    f = ctx.frame
    table, hazards = tables
    region = region_masks(f, VLP16, regions)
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


HEADS_ONLY = ("val_seed", "extra_train_seeds", "batch_size", "crop", "val_stride")
"""Data settings only the learned heads read (the fusion fit reads the training rendering alone)."""


def fusion_model(cfg: DictConfig, dm, method: ProbabilisticFusion, log: Log):
    """The probabilistic fusion's weights, fitted on the training rendering (``data.train_seed``)
    with the online pipeline and its depth densifier, cached under ``eval.detectors.cache_dir``
    (keyed by what the fit reads: not the test rendering)."""
    d = cfg.data
    parts = {
        "online": method.settings(),
        "densifier": OmegaConf.to_container(compose_option("densifier", method.densifier), resolve=True),
        "tau": method.tau,
        "datamodule": {
            k: v
            for k, v in cast(dict, OmegaConf.to_container(d.datamodule, resolve=True)).items()
            if k not in (*NOT_TRAINING, *HEADS_ONLY)
        }
        | {"train_scenarios": list(dm.train_scenarios)},
        "scenes": SCENE_VERSION,
        "terms": list(TERMS),
        "features": FEATURES_VERSION,
    }

    def fit():
        name = method.densifier
        module = instantiate(compose_option("densifier", name))
        cache = DensifiedCache(cfg.model.cache_dir, [name]) if cfg.model.get("cache_densified") else None
        seqs = [(dm.scenario_frames(s, d.train_seed), dm.sweeps(s, d.train_seed)) for s in dm.train_scenarios]
        return fit_fusion(
            seqs, method.make_online, lambda f: run_densifier(module, f.grey, f.sparse, cache, name)[:3], method.tau
        )

    return load_or_fit_fusion(cfg.eval.detectors.cache_dir, parts, fit, log)


def figure_frame(frames) -> int:
    """The frame of the figures: the first with a hazard inside the LiDAR blind spot (else the middle)."""
    for k, f in enumerate(frames):
        if f.gt_instance is not None and f.gt_instance.any():
            blind = region_masks(f, VLP16, ("blind_spot",))["blind_spot"]
            if int((f.gt_instance[blind] > 0).sum()) >= 10:
                return k
    return len(frames) // 2


def depth_scores(ctx: FrameContext, max_depth: float) -> dict:
    """Depth and uncertainty metrics of every evaluated densifier against the frame's ground truth."""
    f = ctx.frame
    m = (f.gt_range > 0) & (f.gt_range < max_depth)
    out = {}
    for name in ctx.densifiers:
        try:
            dn = ctx.densified(name)
        except Exception:  # reported by the method that uses it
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
    """Per (scenario, densifier): frame means of the depth metrics and the median time (ms)."""
    rows = []
    for s, frames in acc.items():
        for name in frames[0]:
            vals = [fr[name] for fr in frames]
            keys = [k for k in vals[0] if k not in ("n", "ms")]
            row: dict[str, Any] = {"scenario": f"scenario{s}", "method": f"depth:{name}"}
            row.update({k: float(np.nanmean([v[k] for v in vals])) for k in keys})
            row["ms"] = float(np.median([v["ms"] for v in vals]))
            rows.append(row)
    return rows


def write_figures(folder: Path, scenario, ctx: FrameContext, masks: dict, cfg: DictConfig) -> None:
    """Figs. 9-11 of the paper for one frame: LiDAR/depth/std, the grids, free space per method."""
    f = ctx.frame
    name = cfg.eval.figure_densifier or next(iter(ctx.densifiers))
    dn = ctx.densified(name)
    fig9(folder / f"fig9_scenario{scenario}.png", f, dn.depth, dn.variance, name)
    grids = {t: ctx.grids[k] for k, t in FIG10_GRIDS.items() if k in ctx.grids}
    if grids:
        fig10(folder / f"fig10_scenario{scenario}.png", grids, ctx.grid_spec, VLP16.blind_spot_range())
    panels = {"ground truth": f.gt_free}
    for mname in cfg.eval.figure_methods:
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
