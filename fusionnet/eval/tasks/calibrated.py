"""Hold-out rows with calibrated predictive intervals, and frames pooled (``fusionnet-eval`` on real data)."""

from __future__ import annotations

import math
from typing import Any

import torch

from fusionnet.metrics.intervals import leave_one_out_intervals

XCAL = ":xcal"  # suffix of the rows with leave-one-frame-out Student-t intervals
SCAL = ":scal"  # ... leave-one-image-sector-out
INTERVAL_CALIBRATIONS = ("frame", "sector", "none")


def check_calibration(unit: str, sectors: int) -> None:
    """Raise ``ValueError`` for an unknown ``unit`` or fewer than 2 ``sectors``."""
    if unit not in INTERVAL_CALIBRATIONS:
        raise ValueError(f"unknown interval_calibration {unit!r}; use one of {INTERVAL_CALIBRATIONS}")
    if isinstance(sectors, bool) or not isinstance(sectors, int) or sectors < 2:
        raise ValueError(f"interval_sectors must be an integer >= 2, got {sectors!r}")


def with_calibrated_rows(rows: list[dict], scored: dict, unit: str, sectors: int) -> list[dict]:
    """``rows`` with a calibrated-interval row after each row with a variance; ``scored[method]``
    lists ``(row, error, variance, sector of each return)`` per frame. ``unit`` ``frame``: rows
    ``depth:<name>:xcal``, the same predictions scored with Student-t intervals fitted on the *other*
    frames' scored returns (leave one frame out, :func:`leave_one_out_intervals`; columns ``dof`` and
    ``interval_scale`` give the fit; errors and AUSE are the row's). ``sector``: rows ``:scal``,
    the units left out being ``sectors`` equal column blocks of each frame (spatial cross-validation;
    on one frame the same scene calibrates itself elsewhere, a weaker claim than other frames).
    Methods with fewer than 2 units get no row."""
    extra: dict[int, dict] = {}
    suffix = XCAL if unit == "frame" else SCAL
    for runs in scored.values():
        zs, labels = [], []
        for k, (_, e, v, sec) in enumerate(runs):
            zs.append(e / v.double().clamp_min(1e-12).sqrt())
            labels.append(torch.full_like(sec, k) if unit == "frame" else k * sectors + sec)
        z, lab = torch.cat(zs), torch.cat(labels)
        if int(torch.unique(lab).numel()) < 2:
            continue
        fits = leave_one_out_intervals(z, lab)
        for k, (row, e, v, _) in enumerate(runs):
            own = lab[sum(t.numel() for t in zs[:k]) :][: zs[k].numel()]
            cols: dict[str, list] = {"nll": [], "cov1": [], "cov2": []}
            for u in torch.unique(own).tolist():  # each unit scored with its own intervals
                m = own == u
                for key, val in fits[u].metrics(e[m], v[m].double()).items():
                    cols[key].append((val, int(m.sum())))
            x = {**row, "method": row["method"] + suffix}
            x.update({key: sum(a * n for a, n in vals) / zs[k].numel() for key, vals in cols.items()})
            if unit == "frame":
                x.update(dof=fits[k].dof, interval_scale=fits[k].scale)
            extra[id(row)] = x
    out = []
    for r in rows:
        out.append(r)
        if id(r) in extra:
            out.append(extra[id(r)])
    return out


def pooled_rows(rows: list[dict]) -> list[dict]:
    """Per method, its frames pooled: MAE / NLL / coverages weighted by each frame's scored returns,
    RMSE from the pooled squared errors (rows with an ``error`` are left out)."""
    by: dict[str, list[dict]] = {}
    for r in rows:
        if "error" not in r and r.get("n_points"):
            by.setdefault(r["method"], []).append(r)
    out = []
    for method, rs in by.items():
        n = sum(r["n_points"] for r in rs)
        p: dict[str, Any] = {"method": method, "frames": len(rs), "n_points": n}
        p["mae"] = sum(r["mae"] * r["n_points"] for r in rs) / n
        p["rmse"] = math.sqrt(sum(r["rmse"] ** 2 * r["n_points"] for r in rs) / n)
        for k in ("nll", "cov1", "cov2"):
            p[k] = sum(r.get(k, math.nan) * r["n_points"] for r in rs) / n
        out.append(p)
    return out
