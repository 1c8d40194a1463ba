#!/usr/bin/env python
"""How far robust DCT smoothing (``smoothn``, the ``dct`` baseline and the sensor GPs' fill) stops
from the penalised least-squares minimiser it describes, and what the minimiser scores.

``smoothn`` iterates Garcia's fixed point ``z <- IDCT(Gamma DCT(W (y - z) + z))`` from a nearest-
neighbour fill and stops when ``z`` changes by less than ``tol`` (relative). At LiDAR sparsity
(4 % of the pixels observed) that iteration contracts slowly, so it stops early. Here the same
problem, ``(W + s L) z = W y`` with the same three bisquare steps, is also solved by preconditioned
conjugate gradients (preconditioner ``I + s L``, diagonal in the DCT domain, two transforms an
iteration like the fixed point) to a loose and a tight relative residual, on the KITTI hold-out
input (16 of 64 rings). Printed per frame: the objective of each solution under the tight solve's
final weights, RMSE at the held-out returns, iterations and time. A diagnostic: nothing is changed.

    python scripts/analysis/explore_dct_convergence.py [--s 10] [--frames 000000 000001 000002]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from fusionnet.config import shared_data_dir
from fusionnet.data.holdout import ring_holdout
from fusionnet.data.readers.kitti import read_kitti_object_frame
from fusionnet.densify.dct_smoothing import _lambda, _transforms, robust_weights, smoothn
from fusionnet.densify.nearest import nearest_fill
from fusionnet.geometry import estimate_rings


def pcg(y, w, z, s, fwd, inv, lam2, tol, max_iter):
    """``(W + s L) z = W y`` from ``z`` by PCG with ``M = I + s L``; ``M p`` is carried along (so an
    iteration costs one ``M^-1``: two transforms). Returns ``(z, iterations)``."""
    md = 1 + s * lam2

    def minv(r):
        return inv(fwd(r) / md)

    b = w * y
    r = b - ((w - 1) * z + inv(fwd(z) * md))
    nb = float(torch.linalg.vector_norm(b)) or 1.0
    zp = minv(r)
    p, q, rz, it = zp.clone(), r.clone(), float((r * zp).sum()), 0
    while float(torch.linalg.vector_norm(r)) / nb > tol and it < max_iter:
        it += 1
        ap = (w - 1) * p + q  # A p = (W - I) p + M p
        alpha = rz / float((p * ap).sum())
        z, r = z + alpha * p, r - alpha * ap
        zp = minv(r)
        rz_new = float((r * zp).sum())
        p, q, rz = zp + (rz_new / rz) * p, r + (rz_new / rz) * q, rz_new
    return z, it


def robust_pcg(y, w, s, tol, max_iter):
    """smoothn's three robust steps with PCG solves; returns ``(z, iterations per step, final weights)``."""
    fwd, inv, lam2 = _transforms(_lambda(*y.shape, y.dtype, y.device).square())
    z = torch.where(w > 0, y, nearest_fill(torch.where(w > 0, y, torch.zeros_like(y))[None, None])[0, 0])
    wt, its = w.clone(), []
    for _ in range(3):
        z, it = pcg(y, wt, z, s, fwd, inv, lam2, tol, max_iter)
        its.append(it)
        wt = robust_weights(y, z, w, s)
    return z, its, wt


def objective(y, w, z, s) -> float:
    fwd, _, lam2 = _transforms(_lambda(*y.shape, y.dtype, y.device).square())
    c = fwd(z)
    return float((w * (y - z) ** 2).sum() + s * (lam2 * c * c).sum())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--s", type=float, default=10.0, help="smoothing (the dct baseline's: 10)")
    ap.add_argument("--frames", nargs="+", default=["000000", "000001", "000002"])
    ap.add_argument("--loose", type=float, default=1e-2)
    ap.add_argument("--tight", type=float, default=1e-4)
    a = ap.parse_args()
    torch.set_num_threads(2)
    root = shared_data_dir() / "kitti_object_3frames/data/object/training"
    report = []
    print("| frame | solver | objective | RMSE held-out (m) | iterations | ms |\n|---|---|---|---|---|---|")
    for fr in a.frames:
        f = read_kitti_object_frame(root, fr)
        f.ring = estimate_rings(f.points, 64, "scan")
        h = ring_holdout(f, 4)
        y, m = h.sparse.double(), h.target > 0
        w = (y > 0).double()
        runs = {}
        t0 = time.perf_counter()
        runs["smoothn (fixed point)"] = (smoothn(y, w, a.s, True)[0], "-", time.perf_counter() - t0)
        for name, tol, cap in (("PCG loose", a.loose, 300), ("PCG tight", a.tight, 3000)):
            t0 = time.perf_counter()
            z, its, wt = robust_pcg(y, w, a.s, tol, cap)
            runs[f"{name} ({tol:g})"] = (z, "/".join(map(str, its)), time.perf_counter() - t0)
        for name, (z, its, dt) in runs.items():
            obj, rmse = objective(y, wt, z, a.s), float(((z[m] - h.target[m].double()) ** 2).mean().sqrt())
            report.append({"frame": fr, "solver": name, "objective": obj, "rmse": rmse, "iterations": its, "s": dt})
            print(f"| {fr} | {name} | {obj:.1f} | {rmse:.3f} | {its} | {1000 * dt:.0f} |")
    Path("outputs").mkdir(exist_ok=True)
    Path("outputs/explore_dct_convergence.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
