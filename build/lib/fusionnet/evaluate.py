"""``fusionnet-eval``: the six-scenario evaluation of every method (paper Table 1 and more).

Pipeline per scenario: simulate (cached) a training and a test rendering (different seeds); train
the HOG + SVM image detector on 8 training frames (1,200 patches) and the learned heads on the
training frames; on every test frame compute the free-space mask of each method and pool the
confusion counts per (scenario, method). Writes ``results.json``, ``results.md`` and figures into
the run directory and prints the tables.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import hydra
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from fusionnet.paths import CONFIG_DIR, register_resolvers

PAPER_TABLE1 = {
    "depth:gp": (0.933, 0.908, 0.485),
    "depth:cp": (0.800, 0.827, 0.383),
    "depth:dct": (0.923, 0.921, 0.467),
}


def _densifier_set(cfg: DictConfig) -> dict[str, DictConfig]:
    from fusionnet.pipeline import densifier_config

    if cfg.get("densifier") is not None:
        name = cfg.get("densifier_name") or _hydra_choice("densifier") or _config_name(cfg.densifier) or "custom"
        return {name: cfg.densifier}
    return {n: densifier_config(n) for n in cfg.densifiers}


def _config_name(node: DictConfig) -> str | None:
    """Which ``configs/densifier/*.yaml`` a composed node came from (outside a Hydra app)."""
    from fusionnet.pipeline import densifier_config

    want = OmegaConf.to_container(node, resolve=True)
    for p in sorted((CONFIG_DIR / "densifier").glob("*.yaml")):
        if OmegaConf.to_container(densifier_config(p.stem), resolve=True) == want:
            return p.stem
    return None


def _hydra_choice(group: str) -> str | None:
    try:
        from hydra.core.hydra_config import HydraConfig

        return HydraConfig.get().runtime.choices.get(group)
    except ValueError:
        return None


def _counts(pred: torch.Tensor, gt: torch.Tensor) -> np.ndarray:
    p, g = pred.bool(), gt.bool()
    return np.array([int((p & g).sum()), int((p & ~g).sum()), int((~p & g).sum()), int((~p & ~g).sum())])


def _metrics(c: np.ndarray) -> dict:
    tp, fp, fn, tn = (int(v) for v in c)
    n = tp + fp + fn + tn

    def r(a, b):
        return a / b if b else math.nan

    return {
        "accuracy": r(tp + tn, n),
        "precision": r(tp, tp + fp),
        "tpr": r(tp, tp + fn),
        "f1": r(2 * tp, 2 * tp + fp + fn),
        "iou": r(tp, tp + fp + fn),
        "n_pixels": n,
    }


def train_svm(cfg: DictConfig, train_frames: list, out_dir: Path):
    from fusionnet.fsd.svm import HOGSVMDetector

    rng = np.random.default_rng(cfg.seed)
    k = min(cfg.fsd.svm.train_frames, len(train_frames))
    pick = [train_frames[i] for i in sorted(rng.choice(len(train_frames), k, replace=False))]
    det = HOGSVMDetector(
        patch=cfg.fsd.svm.patch, C=cfg.fsd.svm.C, gamma=cfg.fsd.svm.gamma, folds=cfg.fsd.svm.folds, seed=cfg.seed
    )
    det.fit([f.grey for f in pick], [f.gt_free for f in pick], n_patches=cfg.fsd.svm.n_patches)
    det.save(out_dir / "svm.joblib")
    return det


def evaluate(cfg: DictConfig, out_dir: str | Path | None = None) -> dict:
    """Run the evaluation; returns ``{"rows", "depth_rows", "motion", "runtime_s", "out_dir"}``."""
    from fusionnet.data.datamodule import ScenarioDataModule
    from fusionnet.fsd.depth_rules import free_from_depth, free_probability
    from fusionnet.geometry.lidar import VLP16
    from fusionnet.metrics.depth import depth_errors, uncertainty_metrics
    from fusionnet.ogm import (
        GridSpec,
        conservative_fusion,
        grid_to_mask,
        image_grid,
        image_log_odds,
        lidar_grid,
        uncertainty_fusion,
    )
    from fusionnet.pipeline import build_densifier, densify, load_frames
    from fusionnet.train import train_heads
    from fusionnet.viz_figures import fig9, fig10, fig11

    t0 = time.perf_counter()
    torch.manual_seed(cfg.seed)
    out_dir = Path(out_dir or cfg.paths.output_dir)
    (out_dir / "figures").mkdir(parents=True, exist_ok=True)
    d = cfg.data
    if d.get("kind") in ("real", "sequence"):
        return evaluate_real(cfg, out_dir, t0)
    if d.get("kind") == "road":
        return evaluate_road(cfg, out_dir, t0)
    if d.get("kind") != "scenario":
        raise ValueError(f"data config must have kind 'scenario', 'real', 'sequence' or 'road', got {d.get('kind')!r}")
    dm = ScenarioDataModule(d.scenarios, d.cache_dir, d.frames, d.width, d.height, d.train_seed, d.test_seed)
    dm.prepare_data()
    print(
        f"[{time.perf_counter() - t0:6.1f}s] scenarios {list(d.scenarios)} ready ({d.width}x{d.height}, "
        f"{d.frames} frames each, train seed {d.train_seed}, test seed {d.test_seed})"
    )
    train_frames = [f for s in d.scenarios for f in load_frames(dm.sequence_dir(s, d.train_seed))]
    test = {s: load_frames(dm.sequence_dir(s, d.test_seed)) for s in d.scenarios}
    dens_cfgs = _densifier_set(cfg)
    densifiers = {n: build_densifier(c) for n, c in dens_cfgs.items()}
    svm = train_svm(cfg, train_frames, out_dir)
    print(
        f"[{time.perf_counter() - t0:6.1f}s] SVM: C={svm.best_params_['C']}, gamma={svm.best_params_['gamma']}, "
        f"10-fold CV accuracy {svm.cv_score_:.3f} on {svm.n_train_} patches"
    )
    heads = train_heads(cfg, train_frames, test, out_dir) if cfg.model.enabled else {}
    print(f"[{time.perf_counter() - t0:6.1f}s] heads trained: {sorted(heads)}")
    spec = GridSpec(cfg.ogm.resolution, cfg.ogm.size)
    blind = VLP16.blind_spot_range()
    counts: dict[tuple[int, str], np.ndarray] = {}
    depth_acc: dict[tuple[int, str], list] = {}
    timing: dict[str, list[float]] = {}

    band_counts: dict[tuple[int, str], np.ndarray] = {}

    def add(s, m, pred, gt):
        counts[(s, m)] = counts.get((s, m), 0) + _counts(pred, gt)
        if band is not None:
            band_counts[(s, m)] = band_counts.get((s, m), 0) + _counts(pred[band], gt[band])

    for s, frames in test.items():
        for k, f in enumerate(frames):
            gt = f.gt_free
            band = lidar_band(f, VLP16)
            dense = {}
            for name, mod in densifiers.items():
                t1 = time.perf_counter()
                depth, var = densify(mod, f)
                timing.setdefault(f"depth:{name}", []).append((time.perf_counter() - t1) * 1e3)
                dense[name] = (depth, var)
                add(s, f"depth:{name}", free_from_depth(depth, f.camera, f.h_c, cfg.fsd.tau), gt)
                if var is not None and name == "gp":
                    nv = float(mod.noise_var.detach()) if hasattr(mod, "noise_var") else 0.0
                    pf = free_probability(depth, var + nv, f.camera, f.h_c, cfg.fsd.tau)
                    add(s, "depth:gp-uncertain", pf > cfg.fsd.p_free, gt)
                m = (f.gt_range > 0) & (f.gt_range < cfg.eval.max_depth)
                e = depth_errors(depth, f.gt_range, m)
                u = uncertainty_metrics(depth, var, f.gt_range, m) if var is not None else {}
                depth_acc.setdefault((s, name), []).append({**e, **u})
            p_free = svm.predict_proba(f.grey)
            img_free = p_free > 0.5
            add(s, "image", img_free, gt)
            lg = lidar_grid(f.points, f.h_l, spec, cfg.ogm.obstacle_height)
            ig = image_grid(~img_free, f.camera, f.extrinsics, f.h_l, spec)
            cons = conservative_fusion(lg, ig, spec)
            img_lo = (
                image_log_odds(1 - p_free, f.camera, f.extrinsics, f.h_l, spec) if cfg.ogm.image_probabilities else ig
            )
            unc = uncertainty_fusion(lg, img_lo, blind, spec, cfg.ogm.image_weight)
            for name, g in (("lidar", lg), ("fusion:conservative", cons), ("fusion:uncertainty", unc.state)):
                add(s, name, grid_to_mask(g, f.camera, f.extrinsics, f.h_l, spec), gt)
            head_masks = {}
            # the heads were trained on the same densifier's output (train._densifier): gp by default
            hd, hv = dense["gp"] if "gp" in dense else next(iter(dense.values()))
            hv = torch.ones_like(hd) if hv is None else hv
            for hname, h in heads.items():
                batch = {"grey": f.grey[None, None], "depth": hd[None, None], "var": hv[None, None]}
                head_masks[hname] = h.predict_free(batch)[0, 0]
                add(s, hname, head_masks[hname], gt)
            if k == len(frames) // 2 and cfg.eval.figures:
                gp = dense.get("gp", next(iter(dense.values())))
                fig9(out_dir / "figures" / f"fig9_scenario{s}.png", f, gp[0], gp[1])
                fig10(out_dir / "figures" / f"fig10_scenario{s}.png", lg, ig, cons, unc.state, spec, blind)
                masks = {
                    "ground truth": gt,
                    "depth:gp": free_from_depth(gp[0], f.camera, f.h_c, cfg.fsd.tau),
                    "image": img_free,
                    "fusion:uncertainty": grid_to_mask(unc.state, f.camera, f.extrinsics, f.h_l, spec),
                }
                if head_masks:
                    masks[next(iter(head_masks))] = next(iter(head_masks.values()))
                fig11(out_dir / "figures" / f"fig11_scenario{s}.png", f.rgb, masks)
        print(f"[{time.perf_counter() - t0:6.1f}s] scenario {s}: {len(frames)} test frames scored")
    rows = []
    methods = list(dict.fromkeys(m for _, m in counts))
    for s in test:
        for m in methods:
            rows.append({"scenario": f"scenario{s}", "method": m, **_metrics(counts[(s, m)])})
    for m in methods:
        rows.append({"scenario": "all", "method": m, **_metrics(sum(counts[(s, m)] for s in test))})
    band_rows = [
        {"scenario": "all", "method": m, "region": "lidar_band", **_metrics(sum(band_counts[(s, m)] for s in test))}
        for m in methods
        if (test and band_counts)
    ]
    depth_rows = []
    for (s, name), lst in depth_acc.items():
        keys = [k for k in lst[0] if k != "n"]
        depth_rows.append(
            {
                "scenario": f"scenario{s}",
                "method": f"depth:{name}",
                **{k: float(np.nanmean([x[k] for x in lst])) for k in keys},
                "ms": float(np.median(timing[f"depth:{name}"])),
            }
        )
    motion = motion_spread(cfg) if cfg.eval.motion else []
    runtime = time.perf_counter() - t0
    result = {
        "rows": rows,
        "band_rows": band_rows,
        "depth_rows": depth_rows,
        "motion": motion,
        "runtime_s": runtime,
        "out_dir": str(out_dir),
        "config": OmegaConf.to_container(cfg, resolve=False),
    }
    (out_dir / "results.json").write_text(json.dumps(rows, indent=1))
    (out_dir / "results_full.json").write_text(json.dumps(result, indent=1, default=str))
    md = results_markdown(rows, depth_rows, motion, runtime, cfg, band_rows)
    (out_dir / "results.md").write_text(md)
    print(md)
    print(
        f"wrote {out_dir / 'results.json'}, {out_dir / 'results.md'} and {out_dir / 'figures'} (total {runtime:.1f} s)"
    )
    return result


def evaluate_real(cfg: DictConfig, out_dir: Path, t0: float) -> dict:
    """Beam hold-out on a real dataset (``data=kitti_object|vlp16_sample|nuscenes``): every densifier
    fills the image from the kept rings and is scored at the held-out rings' returns."""

    from fusionnet.holdout_eval import evaluate_holdout, format_table
    from fusionnet.pipeline import build_densifier

    d = cfg.data
    frames = real_frames(d)
    densifiers = {n: build_densifier(c) for n, c in _densifier_set(cfg).items()}
    protocol = d.get("protocol", "every")
    rows = evaluate_holdout(
        frames, densifiers, d.keep_every, 0, d.name, fit_iters=cfg.eval.fit_iters, protocol=protocol
    )
    if cfg.eval.figures:
        from fusionnet.viz_figures import fig_real

        gp = densifiers.get("gp", next(iter(densifiers.values())))
        for f in frames:
            fig_real(out_dir / "figures" / f"real_{f.name}.png", f, gp, d.keep_every)
    runtime = time.perf_counter() - t0
    (out_dir / "results.json").write_text(json.dumps(rows, indent=1))
    what = "each ring held out in turn" if protocol == "leave_one_out" else f"1 ring in {d.keep_every} as input"
    md = (
        f"# fusionnet evaluation: {d.name}, beam hold-out ({what})\n\n"
        + format_table(rows)
        + f"\n\nRuntime {runtime:.0f} s.\n"
    )
    (out_dir / "results.md").write_text(md)
    print(md)
    print(f"wrote {out_dir / 'results.json'} and {out_dir / 'results.md'}")
    return {"rows": rows, "runtime_s": runtime, "out_dir": str(out_dir)}


def read_road_mask(path: str | Path) -> tuple[torch.Tensor, torch.Tensor]:
    """A KITTI road ground-truth PNG: magenta (255, 0, 255) road, red (255, 0, 0) not road, black
    outside the valid area. Returns ``(road, valid)`` (H, W) bool."""
    from fusionnet.data.frame import read_image_rgb

    m = read_image_rgb(path).astype(np.int32)
    road = (m[..., 0] > 127) & (m[..., 2] > 127)
    valid = m.sum(-1) > 0
    if not valid.any():
        raise ValueError(f"{path}: no valid pixel (not a KITTI road mask?)")
    return torch.from_numpy(road), torch.from_numpy(valid)


def max_f(prob: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor, steps: int = 101) -> tuple[float, float]:
    """KITTI road MaxF: the best F1 over thresholds of a probability map, and that threshold."""
    p, g = prob[valid].float(), gt[valid].bool()
    best = (0.0, 0.5)
    for th in torch.linspace(0, 1, steps).tolist():  # thresholds, not pixels
        pr = p >= th
        tp = int((pr & g).sum())
        f1 = 2 * tp / max(int(pr.sum()) + int(g.sum()), 1)
        if f1 > best[0]:
            best = (f1, th)
    return best


def evaluate_road(cfg: DictConfig, out_dir: Path, t0: float) -> dict:
    """Camera-only transfer test on KITTI road frames: the HOG + SVM detector and the grey-only head,
    trained on the scenarios, scored against the road masks (accuracy, precision, TPR, F1, MaxF)."""
    from fusionnet.data.datamodule import ScenarioDataModule
    from fusionnet.data.frame import read_image_rgb, rgb_to_grey
    from fusionnet.pipeline import load_frames
    from fusionnet.train import train_heads
    from fusionnet.viz_figures import fig11

    d = cfg.data
    tr = d.train
    dm = ScenarioDataModule(tr.scenarios, tr.cache_dir, tr.frames, tr.width, tr.height, tr.train_seed, tr.test_seed)
    dm.prepare_data()
    train_frames = [f for s in tr.scenarios for f in load_frames(dm.sequence_dir(s, tr.train_seed))]
    svm = train_svm(cfg, train_frames, out_dir)
    test = {s: load_frames(dm.sequence_dir(s, tr.test_seed)) for s in tr.scenarios}
    head_cfg = OmegaConf.merge(cfg, {"model": {"ablation": [["grey"]]}})
    heads = train_heads(head_cfg, train_frames, test, out_dir) if cfg.model.enabled else {}
    rows = []
    for fr in d.frames:
        rgb = read_image_rgb(Path(d.root) / fr.image)
        road, valid = read_road_mask(Path(d.root) / fr.gt)
        if road.shape != rgb.shape[:2]:
            raise ValueError(f"{fr.gt}: mask {tuple(road.shape)} does not match image {rgb.shape[:2]}")
        grey = rgb_to_grey(rgb)
        probs = {"image": svm.predict_proba(grey)}
        for name, h in heads.items():
            with torch.no_grad():
                probs[name] = torch.sigmoid(h({"grey": grey[None, None]}))[0, 0]
        masks = {"ground truth": road & valid}
        for name, p in probs.items():
            m = _metrics(_counts((p > 0.5)[valid], road[valid]))
            mf, th = max_f(p, road, valid)
            rows.append(
                {
                    "dataset": d.name,
                    "frame": Path(fr.image).stem,
                    "method": name,
                    **m,
                    "max_f": mf,
                    "max_f_threshold": th,
                }
            )
            masks[name] = p > 0.5
        if cfg.eval.figures:
            fig11(out_dir / "figures" / f"road_{Path(fr.image).stem}.png", rgb, masks)
    runtime = time.perf_counter() - t0
    (out_dir / "results.json").write_text(json.dumps(rows, indent=1))
    L = [
        f"# fusionnet evaluation: {d.name} (camera only; detectors trained on the scenarios)",
        "",
        "| frame | method | accuracy | precision | TPR | F1 | MaxF |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        L.append(
            f"| {r['frame']} | {r['method']} | {_fmt(r['accuracy'])} | {_fmt(r['precision'])} | "
            f"{_fmt(r['tpr'])} | {_fmt(r['f1'])} | {_fmt(r['max_f'])} |"
        )
    md = "\n".join(L) + f"\n\nRuntime {runtime:.0f} s.\n"
    (out_dir / "results.md").write_text(md)
    print(md)
    return {"rows": rows, "runtime_s": runtime, "out_dir": str(out_dir)}


def real_frames(d: DictConfig) -> list:
    """Frames (with ring indices) of a real dataset config or of a sequence folder."""
    from hydra.utils import instantiate

    from fusionnet.data.frame import LidarCameraFrame
    from fusionnet.data.sequence import Sequence
    from fusionnet.geometry.lidar import estimate_rings

    frames = []
    if d.kind == "sequence":
        seq = Sequence(d.path)
        for i in range(len(seq)):
            s = seq.load(i)
            frames.append(
                LidarCameraFrame(
                    s.points, s.rgb, seq.camera_of(i), seq.extrinsics_of(i), s.intensity, s.ring, f"{seq.name}_{i:03d}"
                )
            )
    else:
        for fr in d.frames:
            frames.append(instantiate(OmegaConf.merge(d.reader, {} if fr is None else {"frame": fr})))
    for f in frames:
        if d.rings.method in ("scan", "elevation") or f.ring is None:
            method = d.rings.method if d.rings.method in ("scan", "elevation") else "elevation"
            f.ring = estimate_rings(f.points, d.rings.n, method)
    return frames


def motion_spread(cfg: DictConfig) -> list[dict]:
    """Spread (5-95 % range, along x) of a static obstacle's returns when the sweeps of the last 1 s
    or 2 s are stacked, with and without ego-motion compensation (paper §4.4.1)."""
    from fusionnet.data.scenarios import get_scenario
    from fusionnet.data.scene import LABELS
    from fusionnet.data.simulator import LIDAR_HZ, Simulator
    from fusionnet.ogm.accumulate import accumulate_sweeps, spread

    sc = get_scenario(cfg.eval.motion_scenario)
    sim = Simulator(sc, seed=cfg.data.test_seed)
    t_now = round(sc.drive_time - 1.0, 1)  # still driving; 2 s of sweeps before it
    rows = []
    for window in (1.0, 2.0):
        n = int(round(window * LIDAR_HZ))
        times = [t_now - k / LIDAR_HZ for k in range(n)][::-1]
        sweeps = [sim.scan_lidar(t) for t in times]
        pts = [s.points() for s in sweeps]
        poses = [sim.trajectory.pose_matrix(t) for t in times]
        for comp in (False, True):
            acc = accumulate_sweeps(pts, poses, len(pts) - 1, comp)
            lab = torch.cat([s.label for s in sweeps])
            # the obstacle ahead: obstacle returns within 1 m of the path
            m = (lab == LABELS["obstacle"]) & (acc[:, 1].abs() < 1.0) & (acc[:, 0] > 0)
            rows.append(
                {
                    "scenario": sc.id,
                    "window_s": window,
                    "compensated": comp,
                    "sweeps": n,
                    "spread_m": spread(acc[m, 0]),
                    "n_points": int(m.sum()),
                }
            )
    return rows


def _fmt(v, nd=3):
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.{nd}f}"
    return str(v)


def lidar_band(frame, lidar) -> torch.Tensor:
    """Pixels whose camera latitude lies within the LiDAR's vertical field of view (H, W) bool: where
    the densifiers have LiDAR data around them (below it, the floor is in the LiDAR's blind spot)."""
    rays = frame.camera.rays(torch.float32)
    lat = torch.rad2deg(torch.asin((-rays[..., 2]).clamp(-1, 1)))
    lo, hi = -max(lidar.elevations_deg), -min(lidar.elevations_deg)
    return (lat >= lo) & (lat <= hi)


def results_markdown(rows, depth_rows, motion, runtime, cfg, band_rows=()) -> str:
    """The tables: Table 1 (depth-based FSD per densifier, pooled over scenarios, paper alongside),
    all methods per scenario, depth/uncertainty metrics, and the motion-spread table."""
    L = [
        "# fusionnet evaluation",
        "",
        f"Scenarios {list(cfg.data.scenarios)}, {cfg.data.width}x{cfg.data.height}, {cfg.data.frames} test frames "
        f"each (test seed {cfg.data.test_seed}; training seed {cfg.data.train_seed}). Runtime {runtime:.0f} s.",
        "",
        "## Table 1: free space from fused depth (all scenarios pooled)",
        "",
        "| densifier | accuracy | precision | TPR | F1 | IoU | paper accuracy | paper precision | paper TPR |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r["scenario"] == "all" and r["method"].startswith("depth:"):
            p = PAPER_TABLE1.get(r["method"], ("", "", ""))
            L.append(
                f"| {r['method']} | {_fmt(r['accuracy'])} | {_fmt(r['precision'])} | {_fmt(r['tpr'])} | "
                f"{_fmt(r['f1'])} | {_fmt(r['iou'])} | {p[0]} | {p[1]} | {p[2]} |"
            )
    if band_rows:
        L += [
            "",
            "### The same within the LiDAR's vertical field of view (camera latitude -15..+15 deg)",
            "",
            "Below it the floor lies in the LiDAR's blind spot, where no densifier has data nearby.",
            "",
            "| method | accuracy | precision | TPR | F1 | IoU |",
            "|---|---|---|---|---|---|",
        ]
        for r in band_rows:
            L.append(
                f"| {r['method']} | {_fmt(r['accuracy'])} | {_fmt(r['precision'])} | {_fmt(r['tpr'])} | "
                f"{_fmt(r['f1'])} | {_fmt(r['iou'])} |"
            )
    L += [
        "",
        "## All methods (all scenarios pooled)",
        "",
        "| method | accuracy | precision | TPR | F1 | IoU |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r["scenario"] == "all":
            L.append(
                f"| {r['method']} | {_fmt(r['accuracy'])} | {_fmt(r['precision'])} | {_fmt(r['tpr'])} | "
                f"{_fmt(r['f1'])} | {_fmt(r['iou'])} |"
            )
    L += [
        "",
        "## Per scenario",
        "",
        "| scenario | method | accuracy | precision | TPR | F1 | IoU |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r["scenario"] != "all":
            L.append(
                f"| {r['scenario']} | {r['method']} | {_fmt(r['accuracy'])} | {_fmt(r['precision'])} | "
                f"{_fmt(r['tpr'])} | {_fmt(r['f1'])} | {_fmt(r['iou'])} |"
            )
    if depth_rows:
        L += [
            "",
            f"## Depth and uncertainty (pixels with ground truth < {cfg.eval.max_depth} m)",
            "",
            "| scenario | method | MAE m | RMSE m | NLL | cov ±1σ | cov ±2σ | AUSE | ms/frame |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for r in depth_rows:
            L.append(
                f"| {r['scenario']} | {r['method']} | {_fmt(r['mae'])} | {_fmt(r['rmse'])} | "
                f"{_fmt(r.get('nll', math.nan))} | {_fmt(r.get('cov1', math.nan))} | "
                f"{_fmt(r.get('cov2', math.nan))} | {_fmt(r.get('ause', math.nan))} | {_fmt(r['ms'], 0)} |"
            )
    if motion:
        L += [
            "",
            "## LiDAR accumulation: spread of a static obstacle's returns (paper §4.4.1)",
            "",
            "| scenario | window s | sweeps | ego-motion compensated | spread m (5-95 %) | points |",
            "|---|---|---|---|---|---|",
        ]
        for r in motion:
            L.append(
                f"| {r['scenario']} | {r['window_s']:.0f} | {r['sweeps']} | {r['compensated']} | "
                f"{_fmt(r['spread_m'], 2)} | {r['n_points']} |"
            )
    return "\n".join(L) + "\n"


@hydra.main(version_base="1.3", config_path=str(CONFIG_DIR), config_name="eval")
def main(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig

    torch.set_num_threads(cfg.threads)
    quiet_lightning()
    evaluate(cfg, HydraConfig.get().runtime.output_dir)


def quiet_lightning() -> None:
    """Keep Lightning's per-fit banners out of the evaluation's output."""
    import logging
    import warnings

    import lightning  # noqa: F401  (import first: it sets its own log levels on import)

    for name in ("lightning", "lightning.pytorch", "lightning.fabric"):
        logging.getLogger(name).setLevel(logging.WARNING)
    warnings.filterwarnings("ignore", module="lightning")


register_resolvers()

if __name__ == "__main__":
    main()
