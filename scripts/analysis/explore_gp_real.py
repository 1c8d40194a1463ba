"""Exploration (a GP that beats DCT on real LiDAR): RMSE and ±1σ / ±2σ coverage on the
three KITTI frames (16 of 64 rings in, scored at the held-out rings) of GP variants that the
shipped configs do not cover: inverse-depth GPs with a per-window constant or plane mean, and GPs on
the residual of the DCT or guided fill (log and linear depth; Gaussian and Student-t noise). Prints a table, writes
outputs/explore_gp_real.json.

    python scripts/analysis/explore_gp_real.py
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import torch
from hydra.utils import instantiate

from fusionnet.cli.compose import compose_option
from fusionnet.config import shared_data_dir
from fusionnet.data.holdout import ring_holdout
from fusionnet.data.readers.kitti import read_kitti_object_frame
from fusionnet.densify import ConstantMean, FillMean, GaussianLikelihood, GPDensifier, PlaneMean, StudentTLikelihood
from fusionnet.densify.kernels import SpatialGreyKernel
from fusionnet.geometry import estimate_rings

SCALE = 10.0  # inverse depth in units of 1 / (10 m), so that its values are O(1)


def _frames():
    root = shared_data_dir() / "kitti_object_3frames/data/object/training"
    out = []
    for fid in ("000000", "000001", "000002"):
        f = read_kitti_object_frame(root, fid)
        f.ring = estimate_rings(f.points, 64, "scan")
        out.append((f, ring_holdout(f, 4)))
    return out


def _inverse(gp: GPDensifier):
    """Depth from a GP on inverse depth (delta-method variance), never beyond 1.2x the farthest input."""

    def run(grey, sparse):
        w = torch.where(sparse > 0, SCALE / sparse.clamp_min(1e-3), torch.zeros_like(sparse))
        wh, vw = gp(grey, w)
        wh = wh.clamp_min(SCALE / (float(sparse.max()) * 1.2))
        return SCALE / wh, vw * SCALE**2 / wh**4

    return run


def _variants():
    dct, guided = (instantiate(compose_option("densifier", n)) for n in ("dct", "guided"))
    out = {"dct": dct, "guided": guided, "gp (shipped)": instantiate(compose_option("densifier", "gp"))}

    def k(kr, kc, ki, sf):
        return SpatialGreyKernel(k_p=kc, k_p_rows=kr, k_i=ki, outputscale=sf)

    for mean, ctx in (("constant", 16), ("plane", 8), ("plane", 16)):
        noise = GaussianLikelihood(0.01, 0.005)
        prior = ConstantMean() if mean == "constant" else PlaneMean()
        gp = GPDensifier(kernel=k(400, 64, 0.003, 0.05), likelihood=noise, mean=prior, context=ctx)
        out[f"inverse depth, {mean} mean, context {ctx}"] = _inverse(gp)
    for noise in ("gaussian", "student_t"):  # the README's "what made the difference"
        lik = (GaussianLikelihood if noise == "gaussian" else StudentTLikelihood)(0.1, 0.03)
        gp = GPDensifier(kernel=k(400, 16, 0.01, 1.0), likelihood=lik, mean=FillMean(dct), clamp_to_window=False)
        out[f"residual of dct, linear, sf2 1, {noise} noise, unclamped"] = gp
    for name, prior in (("dct", dct), ("guided", guided)):
        for log, sf, sn in ((True, 0.01, 0.02), (True, 0.05, 0.02), (False, 0.3, 0.06)):
            gp = GPDensifier(kernel=k(67.8, 22.8, 0.0003, sf), likelihood=GaussianLikelihood(sn, sn / 2),
                             mean=FillMean(prior), log_depth=log)  # fmt: skip
            out[f"residual of {name}, {'log' if log else 'linear'}, sf2 {sf}"] = gp
    return out


def main() -> None:
    torch.set_num_threads(2)
    frames = _frames()
    rows = []
    for name, fn in _variants().items():
        for f, s in frames:
            t0 = time.perf_counter()
            with torch.no_grad():
                d, v = fn(f.grey[None, None], s.sparse[None, None])
            ms = (time.perf_counter() - t0) * 1e3
            m = s.target > 0
            e = d[0, 0][m] - s.target[m]
            row = {"variant": name, "frame": f.name, "rmse": float(e.pow(2).mean().sqrt()), "ms": ms,
                   "min_depth": float(d.min())}  # fmt: skip
            if v is not None:
                sd = v[0, 0][m].clamp_min(1e-12).sqrt()
                row["cov1"] = float((e.abs() < sd).double().mean())
                row["cov2"] = float((e.abs() < 2 * sd).double().mean())
            rows.append(row)
    print("| variant | RMSE 000000 / 000001 / 000002 m | cov1 | cov2 | ms |\n|---|---|---|---|---|")
    for name in dict.fromkeys(r["variant"] for r in rows):
        rs = [r for r in rows if r["variant"] == name]
        c1 = " / ".join(f"{r['cov1']:.2f}" for r in rs) if "cov1" in rs[0] else ""
        c2 = " / ".join(f"{r['cov2']:.2f}" for r in rs) if "cov2" in rs[0] else ""
        rm = " / ".join(f"{r['rmse']:.3f}" for r in rs)
        print(f"| {name} | {rm} | {c1} | {c2} | {sum(r['ms'] for r in rs) / len(rs):.0f} |")
    Path("outputs").mkdir(exist_ok=True)
    Path("outputs/explore_gp_real.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
