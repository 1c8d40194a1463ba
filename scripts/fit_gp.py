"""Fit a GP densifier config per sensor, honestly: ML-II of its kernel and noise on the *input* rings
of the beam hold-out, then a variance calibration from a second hold-out inside those input rings
(every other input ring predicts the rest). The scored rings never reach the fit. Writes a config
that ``fusionnet-eval densifier=<name>`` uses.

    python scripts/fit_gp.py --data kitti_object --base gp_fill_log --out configs/densifier/gp_kitti.yaml
    python scripts/fit_gp.py --data nuscenes --base gp_fill_log --out configs/densifier/gp_nuscenes.yaml

Prints the fitted values, the inner hold-out coverage before and after calibration, and writes JSON
next to the YAML (``<out>.json``).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import torch
from hydra import compose
from hydra.utils import instantiate

from fusionnet.config import compose_option, hydra_context
from fusionnet.densify.calibration import fit_on_inputs, split_rings
from fusionnet.eval.context import predictive_noise
from fusionnet.eval.tasks.holdout import real_frames
from fusionnet.geometry.projection import project_to_depth_map


def inner_split(frame, keep_every):
    a, b = split_rings(frame.ring, keep_every)
    sa = project_to_depth_map(frame.points[a], frame.camera, frame.extrinsics)
    tb = project_to_depth_map(frame.points[b], frame.camera, frame.extrinsics)
    return sa, torch.where(sa > 0, torch.zeros_like(tb), tb)


def coverage1(gp, splits) -> float:
    inside = total = 0
    with torch.inference_mode():
        for grey, sa, tb in splits:
            d, v = gp(grey, sa[None, None])
            v = v + predictive_noise(gp, v)
            m = tb[None, None] > 0
            z = (d[m] - tb[None, None][m]).abs() / v[m].clamp_min(1e-12).sqrt()
            inside += int((z <= 1).sum())
            total += int(m.sum())
    return inside / max(total, 1)


def calibrate(gp, splits, level=0.6827, steps=14) -> tuple[float, float]:
    """Bisection (in log scale) of ``variance_scale`` until the inner hold-out's ±1σ coverage is ``level``."""
    lo, hi = math.log(1e-3), math.log(1e3)
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        gp.variance_scale = math.exp(mid)
        lo, hi = (mid, hi) if coverage1(gp, splits) < level else (lo, mid)
    gp.variance_scale = math.exp(0.5 * (lo + hi))
    return gp.variance_scale, coverage1(gp, splits)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default="kitti_object")
    ap.add_argument("--base", default="gp_fill_log")
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--iters", type=int, default=120)
    a = ap.parse_args()
    t0 = time.perf_counter()
    with hydra_context():
        cfg = compose("eval", overrides=[f"data={a.data}"])
    k = int(cfg.data.keep_every) if cfg.data.get("protocol", "every") == "every" else 2
    frames = real_frames(cfg.data)
    gp = instantiate(compose_option("densifier", a.base))
    greys = [f.grey[None, None].double() for f in frames]
    inputs = [project_to_depth_map(f.points[f.ring % k == 0], f.camera, f.extrinsics)[None, None] for f in frames]
    hist = fit_on_inputs(gp, greys, inputs, iters=a.iters)
    gp.float()
    splits = [(f.grey[None, None], *inner_split(f, k)) for f in frames]
    before = coverage1(gp, splits)
    scale, after = calibrate(gp, splits)
    ls, sv = gp.kernel.lengthscale.detach(), float(gp.kernel.outputscale)
    kern = {"k_p": float(ls[1] ** 2), "outputscale": sv}
    if ls.numel() > 2 and 2 in gp.kernel.features:
        kern["k_i"] = float(ls[2] ** 2)
    if getattr(gp.kernel, "ard", False):
        kern["k_p_rows"] = float(ls[0] ** 2)
    fitted = {"kernel": kern, "noise_std": math.sqrt(float(gp.noise_var)), "variance_scale": scale}
    report = {"data": a.data, "base": a.base, "keep_every": k, "frames": [f.name for f in frames], **fitted}
    report.update(lml_per_point=[hist[0], hist[-1]], inner_cov1_before=before, inner_cov1_after=after)
    report["seconds"] = round(time.perf_counter() - t0, 1)
    lines = [
        f"# Fitted by: python scripts/fit_gp.py --data {a.data} --base {a.base} --out {a.out}",
        f"# ML-II on the input rings (1 in {k}) of {len(frames)} frames; variance calibrated on a hold-out",
        f"# inside them (inner ±1σ coverage {before:.3f} -> {after:.3f}). The scored rings were never used.",
        "defaults:",
        f"  - {a.base}",
        "  - _self_",
        "kernel:",
        *[f"  {key}: {val:.6g}" for key, val in kern.items()],
        f"noise_std: {fitted['noise_std']:.6g}",
        f"variance_scale: {scale:.6g}",
    ]
    a.out.write_text("\n".join(lines) + "\n")
    a.out.with_suffix(".json").write_text(json.dumps(report, indent=1))
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
