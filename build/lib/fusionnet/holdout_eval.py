"""Beam hold-out evaluation of densifiers on real LiDAR frames (no dense ground truth needed).

Each frame's rings are split (keep every ``keep_every``-th ring as input), every densifier fills
the image from the kept rings, and MAE / RMSE / NLL / coverage / AUSE are measured at the pixels
of the held-out rings. Methods without a variance report NaN for the uncertainty metrics.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable

import numpy as np
import torch
from torch import nn

from fusionnet.data.frame import LidarCameraFrame
from fusionnet.data.holdout import ring_holdout, ring_leave_one_out
from fusionnet.densify.gp_densifier import GPDensifier
from fusionnet.metrics.depth import depth_errors, uncertainty_metrics


def evaluate_holdout(
    frames: Iterable[LidarCameraFrame],
    densifiers: dict[str, nn.Module],
    keep_every: int = 4,
    offset: int = 0,
    dataset: str = "",
    dtype: torch.dtype = torch.float32,
    noisy_variance: bool = True,
    fit_iters: int = 0,
    protocol: str = "every",
) -> list[dict]:
    """One row per (frame, method): ``dataset, frame, method, mae, rmse, nll, cov1, cov2, ause, ms, n_points``.

    Args:
        frames: frames with a ``ring`` index.
        densifiers: name -> module with ``forward(grey, sparse) -> (depth, variance | None)``.
        keep_every, offset: ring split (see :func:`fusionnet.data.holdout.ring_holdout`).
        protocol: ``every`` (keep every ``keep_every``-th ring) or ``leave_one_out`` (each ring in
            turn is held out, the others are the input; errors pooled over the rings).
        noisy_variance: score the GP's predictive variance of a *measurement* (latent variance
            plus ``sigma_n^2``), since the held-out returns are noisy measurements too.
        fit_iters: if > 0, fit each GP's hyperparameters by type-II maximum likelihood on the
            frame's *input* rings first (unsupervised; the held-out rings are never seen); a copy
            of the module is fitted, the configured one is left unchanged.
    """
    import copy

    rows = []
    for frame in frames:
        if protocol == "leave_one_out":
            splits = list(ring_leave_one_out(frame))
        elif protocol == "every":
            splits = [ring_holdout(frame, keep_every, offset)]
        else:
            raise ValueError(f"unknown hold-out protocol {protocol!r}; use 'every' or 'leave_one_out'")
        grey = frame.grey()[None, None].to(dtype)
        for name, module in densifiers.items():
            if fit_iters > 0 and isinstance(module, GPDensifier):
                module = copy.deepcopy(module)
                module.fit(grey, splits[0].sparse[None, None].to(dtype), iters=fit_iters, max_patches=512)
            preds, vars_, targets, times = [], [], [], []
            for split in splits:  # one split (every-k) or one per ring (leave-one-out); metrics pooled
                sparse = split.sparse[None, None].to(dtype)
                with torch.inference_mode():
                    module(grey, sparse)  # warm-up (allocations, thread pools)
                    t0 = time.perf_counter()
                    depth, var = module(grey, sparse)
                    times.append((time.perf_counter() - t0) * 1e3)
                m = split.target > 0
                preds.append(depth[0, 0][m])
                targets.append(split.target.to(dtype)[m])
                if var is not None:
                    v = var[0, 0]
                    if noisy_variance and isinstance(module, GPDensifier):
                        v = v + module.noise_var.detach().to(v)
                    vars_.append(v[m])
            pred, target = torch.cat(preds), torch.cat(targets)
            row = {
                "dataset": dataset,
                "frame": frame.name,
                "method": f"depth:{name}",
                "protocol": protocol,
                "ms": round(float(np.median(times)), 1),
            }
            err = depth_errors(pred, target)
            row.update(mae=err["mae"], rmse=err["rmse"], n_points=err["n"])
            if vars_:
                row.update(uncertainty_metrics(pred, torch.cat(vars_), target))
            else:
                row.update(nll=math.nan, cov1=math.nan, cov2=math.nan, ause=math.nan)
            rows.append(row)
    return rows


def format_table(
    rows: list[dict], keys=("frame", "method", "mae", "rmse", "nll", "cov1", "cov2", "ause", "ms", "n_points")
) -> str:
    """A Markdown table of the rows (floats with 3 decimals)."""

    def fmt(v):
        if isinstance(v, float):
            return "nan" if math.isnan(v) else f"{v:.3f}"
        return str(v)

    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(fmt(r.get(k, "")) for k in keys) + " |" for r in rows]
    return "\n".join(lines)
