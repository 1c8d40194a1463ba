"""Why a GP's ±1σ intervals come out too wide on a beam hold-out: a diagnostic, not a fit.

For one real data config and one densifier config it compares the errors on the inner splits that
``fusionnet-fit`` calibrates on (``scale_matched_split`` at row factors 2 and 3: input rings only)
with the errors on the scored returns, and asks what any Gaussian variance built from the GP's own
terms could reach on the scored returns:

1. ``|error|`` quantiles (50 / 68.3 / 95.4 %) on each inner split (and on one without the row merge:
   every other input ring predicts the rest at full resolution) and on the scored returns;
2. for spread weights b, the variance scale that puts 68.3 % inside ±1σ on each (a1) and the scale
   that would put 95.4 % inside ±2σ (a2): a1 = a2 for Gaussian standardised errors;
3. an *oracle*: the variance ``c0 v + c1 spread + c2`` (v the GP's predictive variance at unit
   calibration) fitted for cov1 = 0.683 and cov2 = 0.954 *on the scored returns themselves*, and the
   coverages it reaches; and how many of the worst scored errors lie where the spread term is high.
   The scored returns are read here only to diagnose; nothing is written but the JSON report;
4. a gap scan: unmerged inner splits with input rings ``1 in g`` (g = 2k, 3k, 4k; targets the other
   input rings) beside the scored protocol (g = k), and the ±1σ scale each needs at spread weight 10:
   whether the scored scale could be extrapolated from splits the input allows;
5. per frame, the scale that gives ±1σ 0.683 on its own scored returns and the ±2σ coverage it then
   gives, for several spread weights: how far apart frames are (a scale calibrated on other frames'
   rings would miss by as much) and the best ±2σ any Gaussian scale reaches with ±1σ at nominal.

    python scripts/analysis/explore_calibration.py [--data kitti_object] [--densifier gp_kitti]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import torch
from hydra import compose
from hydra.utils import instantiate

from fusionnet.cli.compose import compose_option, hydra_context
from fusionnet.data.holdout import ring_holdout
from fusionnet.densify import VarianceFactors
from fusionnet.eval.holdout.inner import masked_split, scale_matched_split


def terms(gp, grey: torch.Tensor, sparse: torch.Tensor, target: torch.Tensor):
    """Errors, unit-calibration predictive variance and spread term at the target pixels."""
    with torch.inference_mode():
        gp.variance_factors = VarianceFactors(spread=0.0)
        o0 = gp.densify(grey[None, None], sparse[None, None])
        gp.variance_factors = VarianceFactors(spread=1.0)
        o1 = gp.densify(grey[None, None], sparse[None, None])
    m = target > 0
    e = (o0.depth[0, 0][m] - target[m]).double()
    pnv = gp.predictive_noise_var
    v = o0.variance[0, 0][m].double() + float(pnv.detach() if torch.is_tensor(pnv) else pnv)
    sp = (o1.variance[0, 0][m] - o0.variance[0, 0][m]).double().clamp_min(0)
    return e, v, sp


def unmerged_terms(gp, f, k: int, g: int):
    """:func:`terms` on the inner split with input rings ``ring % g == 0`` and targets the other
    rings ``ring % k == 0``, at full resolution."""
    split = masked_split(f, f.ring % g == 0, (f.ring % k == 0) & (f.ring % g != 0))
    if split is None:
        raise SystemExit(f"{f.name}: the split 1 ring in {g} has no input or no target")
    return terms(gp, split.grey, split.sparse, split.target)


def pooled(parts):
    return [torch.cat(t) for t in zip(*parts, strict=True)]


def coverage(e, var):
    z = (e / var.sqrt()).abs()
    return float((z < 1).double().mean()), float((z < 2).double().mean())


def oracle(e, v, sp, iters=800, tau=0.05):
    """Non-negative (c0, c1, c2) of ``c0 v + c1 sp + c2`` matching both coverages (smoothed counts)."""
    X = torch.stack((v, sp, torch.ones_like(v)), 1)
    lc = torch.full((3,), -2.0, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.Adam([lc], lr=0.05)
    la = e.abs().clamp_min(1e-9).log()
    for _ in range(iters):
        opt.zero_grad()
        lz = la - 0.5 * (X @ lc.exp() + 1e-9).log()
        c1 = torch.sigmoid(-lz / tau).mean()
        c2 = torch.sigmoid(-(lz - math.log(2)) / tau).mean()
        loss = (c1 - 0.6827) ** 2 + (c2 - 0.9545) ** 2
        loss.backward()
        opt.step()
    c = lc.detach().exp()
    return c.tolist(), coverage(e, X @ c + 1e-9)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default="kitti_object")
    ap.add_argument("--densifier", default="gp_kitti")
    ap.add_argument("--factors", type=int, nargs="+", default=[2, 3])
    a = ap.parse_args()
    torch.set_num_threads(2)
    with hydra_context():
        cfg = compose("eval", overrides=[f"data={a.data}"])
        gp = instantiate(compose_option("densifier", a.densifier))
    if cfg.data.get("protocol", "every") != "every":
        raise SystemExit(f"{a.data}: only the keep-every protocol is diagnosed here")
    k = int(cfg.data.keep_every)
    frames = instantiate(cfg.data.source).frames()
    gp.variance_factors = VarianceFactors()
    sets = {}
    for m in a.factors:
        splits = [scale_matched_split(f, k, m) for f in frames]
        sets[f"inner x{m}"] = pooled([terms(gp, s.grey, s.sparse, s.target) for s in splits])
    # no row merge: input rings ring % g == 0, targets the other input rings (g = 2k here and in the gap scan)
    unmerged = {g: pooled([unmerged_terms(gp, f, k, g) for f in frames]) for g in (2 * k, 3 * k, 4 * k)}
    sets[f"inner 1-in-{2 * k} unmerged"] = unmerged[2 * k]
    sets["scored"] = pooled([terms(gp, f.grey, h.sparse, h.target) for f in frames for h in [ring_holdout(f, k)]])
    report: dict = {"data": a.data, "densifier": a.densifier, "sets": {}}
    print("| set | n | abs error q50 / q68.3 / q95.4 (m) | a1 / a2 at b = 0 | b = 1 | b = 10 |")
    print("|---|---|---|---|---|---|")
    for name, (e, v, sp) in sets.items():
        q = [float(torch.quantile(e.abs(), p)) for p in (0.5, 0.6827, 0.9545)]
        cells, row = [], {"n": e.numel(), "abs_error_quantiles": q}
        for b in (0.0, 1.0, 10.0):
            z = (e / (v + b * sp).sqrt()).abs()
            a1 = float(torch.quantile(z, 0.6827)) ** 2
            a2 = float(torch.quantile(z, 0.9545)) ** 2 / 4
            cells.append(f"{a1:.3g} / {a2:.3g}")
            row[f"b{b:g}"] = {"a1": a1, "a2": a2}
        report["sets"][name] = row
        print(f"| {name} | {e.numel()} | {q[0]:.3f} / {q[1]:.3f} / {q[2]:.3f} | " + " | ".join(cells) + " |")
    e, v, sp = sets["scored"]
    tail = e.abs() > torch.quantile(e.abs(), 0.9545)
    high = float((sp[tail] > torch.quantile(sp, 0.8)).double().mean())
    report["tail_high_spread"] = high
    print(f"\nworst 4.55 % of scored errors: {100 * high:.0f} % of them have a spread above its 80th percentile")
    c, (c1, c2) = oracle(e, v, sp)
    report["oracle"] = {"coef": c, "cov1": c1, "cov2": c2}
    fit = f"var = {c[0]:.3g} v + {c[1]:.3g} spread + {c[2]:.3g}"
    print(f"oracle on the scored returns: {fit}: cov1 {c1:.3f}, cov2 {c2:.3f}")
    gaps = {k: sets["scored"], **unmerged}
    print("\n| input rings 1 in | n | abs error q50 (m) | ±1σ scale at b = 10 |\n|---|---|---|---|")
    report["gap_scan"] = []
    for g, (e, v, sp) in gaps.items():
        a1 = float(torch.quantile((e / (v + 10 * sp).sqrt()).abs(), 0.6827)) ** 2
        q50 = float(torch.quantile(e.abs(), 0.5))
        report["gap_scan"].append({"keep_every": g, "scored": g == k, "n": e.numel(), "q50": q50, "a1_b10": a1})
        print(f"| {g}{' (scored)' if g == k else ''} | {e.numel()} | {q50:.3f} | {a1:.4g} |")
    per_frame = [terms(gp, f.grey, h.sparse, h.target) for f in frames for h in [ring_holdout(f, k)]]
    print("\n| spread weight b | per frame: ±1σ scale / ±2σ coverage at that scale |\n|---|---|")
    report["per_frame"] = []
    for b in (0.0, 1.0, 10.0, 100.0, 1000.0):
        cells = []
        for f, (e, v, sp) in zip(frames, per_frame, strict=True):
            z = (e / (v + b * sp).sqrt()).abs()
            a1 = float(torch.quantile(z, 0.6827)) ** 2
            c2 = float((z < 2 * math.sqrt(a1)).double().mean())
            cells.append(f"{a1:.3g} / {c2:.3f}")
            report["per_frame"].append({"frame": f.name, "b": b, "a1": a1, "cov2_at_a1": c2})
        print(f"| {b:g} | " + " ; ".join(cells) + " |")
    Path("outputs").mkdir(exist_ok=True)
    Path("outputs/explore_calibration.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
