"""The Markdown report of the scenario evaluation (results.md), built with the one table writer."""

from __future__ import annotations

from fusionnet.eval.tables import SCORE_COLUMNS, SCORE_HEADERS, fmt, markdown_table

PAPER_TABLE1 = {
    "depth:gp": (0.933, 0.908, 0.485),
    "depth:cp": (0.800, 0.827, 0.383),
    "depth:dct": (0.923, 0.921, 0.467),
}
PAPER_COLUMNS = ("paper_accuracy", "paper_precision", "paper_tpr")


def _select(rows, region="image", pooled=True, prefix=""):
    return [
        r
        for r in rows
        if r.get("region", "image") == region and (r["scenario"] == "all") == pooled and r["method"].startswith(prefix)
    ]


def _table1(rows) -> list[str]:
    t1 = []
    for r in _select(rows, prefix="depth:"):
        paper = PAPER_TABLE1.get(r["method"], (None, None, None))
        t1.append({**r, **dict(zip(PAPER_COLUMNS, paper, strict=True))})
    cols = ("method", *SCORE_COLUMNS, *PAPER_COLUMNS)
    heads = ("densifier", *SCORE_HEADERS, "paper accuracy", "paper precision", "paper TPR")
    return ["## Table 1: free space from fused depth (all scenarios pooled)", "", markdown_table(t1, cols, heads)]


def _depth(depth_rows, max_depth) -> list[str]:
    cols = ("scenario", "method", "mae", "rmse", "nll", "cov1", "cov2", "ause", "ms")
    heads = ("scenario", "method", "MAE m", "RMSE m", "NLL", "cov ±1σ", "cov ±2σ", "AUSE", "ms/frame")
    out = [
        f"## Depth and uncertainty (pixels with ground truth < {max_depth} m)",
        "",
        markdown_table(depth_rows, cols, heads, {"ms": 0}),
    ]
    failed = [r for r in depth_rows if r.get("failed_frames")]
    if failed:  # their rows above are the means over the frames they densified
        out += ["", "Densifiers that failed on some frames (their rows are over the others):", "",
                markdown_table(failed, ("scenario", "method", "failed_frames", "error"))]  # fmt: skip
    return out


def _motion(motion) -> list[str]:
    cols = ("scenario", "window_s", "sweeps", "compensated", "spread_m", "n_points")
    heads = ("scenario", "window s", "sweeps", "ego-motion compensated", "spread m (5-95 %)", "points")
    return [
        "## LiDAR accumulation: spread of a static obstacle's returns (paper §4.4.1)",
        "",
        markdown_table(motion, cols, heads, {"window_s": 0, "spread_m": 2}),
    ]


REGION_TITLES = {
    "image": "Whole image",
    "blind_spot": "LiDAR blind spot (points below the lowest beam: no return reaches them)",
    "lidar_band": "Within the LiDAR's beams, up to 20 m",
    "beyond": "Beyond (farther than 20 m, above the beams, sky)",
}


def _hazard_table(rows) -> list[str]:
    """Hazard recall per scenario and method, one column per region (recall, with the number of
    visible hazard instances summed over the scored frames)."""
    regions = [r for r in REGION_TITLES if r != "image" and any(x.get("region") == r for x in rows)]
    by: dict[tuple, dict] = {}
    for r in rows:
        if r.get("hazards"):
            by.setdefault((r["scenario"], r["method"]), {})[r.get("region", "image")] = r
    if not by:
        return []
    out = []
    for (sc, m), regs in by.items():
        cell = {g: f"{fmt(regs[g]['hazard_recall'])} ({regs[g]['hazards']})" for g in regs}
        out.append({"scenario": sc, "method": m, **cell})
    cols = ("scenario", "method", "image", *regions)
    return [
        "## Hazard recall (fraction of visible hazard instances called at least half not free; visible count)",
        "",
        markdown_table(out, cols),
        "",
    ]


def _misses(rows) -> list[str]:
    """Pooled, per method: hazard recall and ``false_free`` (share of hazard pixels called free) per
    region, and what a method gives up for them (whole-image F1 and accuracy)."""
    regions = [r for r in ("image", "blind_spot", "lidar_band") if any(x.get("region") == r for x in rows)]
    by: dict[str, dict] = {}
    for r in rows:
        if r["scenario"] == "all" and r.get("region") in regions:
            by.setdefault(r["method"], {})[r["region"]] = r
    out = []
    for m, regs in by.items():
        if not any(regs[g].get("hazards") for g in regs):
            continue
        cell = {
            "method": m,
            "f1": fmt(regs["image"]["f1"]) if "image" in regs else "",
            "acc": fmt(regs["image"]["accuracy"]) if "image" in regs else "",
        }
        for g in regs:
            cell[g] = f"{fmt(regs[g]['hazard_recall'])} / {fmt(regs[g].get('false_free'))}"
        out.append(cell)
    if not out:
        return []
    cols = ("method", "f1", "acc", *regions)
    heads = ("method", "F1 (image)", "accuracy (image)", *(f"{g}: recall / false free" for g in regions))
    return [
        "## What each method misses (all scenarios pooled): hazard recall / share of hazard pixels called free",
        "",
        markdown_table(out, cols, heads),
        "",
    ]


WINNER_POOL = ("lidar", "lidar_memory", "image", "image_selfsup", "fusion:conservative", "fusion:uncertainty",
               "fusion:probabilistic", "fusion:probabilistic-safe")  # fmt: skip


def _winners(rows) -> list[str]:
    """Per scenario and pooled: whole-image F1 of the single-sensor and fusion rows, and the best."""
    sel = [r for r in rows if r.get("region", "image") == "image" and r["method"] in WINNER_POOL]
    if not sel:
        return []
    methods = [m for m in WINNER_POOL if any(r["method"] == m for r in sel)]
    out = []
    for sc in dict.fromkeys(r["scenario"] for r in sel):
        f1 = {r["method"]: r["f1"] for r in sel if r["scenario"] == sc}
        best = max(f1, key=lambda m: f1[m] if f1[m] == f1[m] else -1.0)
        out.append({"scenario": sc, **{m: fmt(f1.get(m)) for m in methods}, "best": best})
    return ["## Whole-image F1 per scenario: the best row", "", markdown_table(out, ("scenario", *methods, "best")), ""]


def scenario_markdown(rows, depth_rows, motion, runtime: float, about: dict) -> str:
    """Table 1 (depth-based FSD per densifier, pooled, paper alongside), every method within the
    LiDAR band and over the whole image, per scenario, depth / uncertainty and the motion table.
    ``about``: the run's ``scenarios``, ``width``, ``height``, ``frames``, ``test_seed``,
    ``train_seed`` and ``max_depth``."""
    d = about
    L = [
        "# fusionnet evaluation",
        "",
        f"Scenarios {list(d['scenarios'])}, {d['width']}x{d['height']}, {d['frames']} test frames each (test seed "
        f"{d['test_seed']}; training seed {d['train_seed']}). Runtime {runtime:.0f} s.",
        "",
        *_table1(rows),
    ]
    L += ["", "## All methods (all scenarios pooled), per region", ""]
    cols = ("method", *SCORE_COLUMNS, "hazards", "hazard_recall", "false_free", "max_f")
    heads = ("method", *SCORE_HEADERS, "hazards", "hazard recall", "false free", "MaxF")
    for region, title in REGION_TITLES.items():
        sel = _select(rows, region=region)
        if sel:
            L += [f"### {title}", "", markdown_table(sel, cols, heads), ""]
    L += _misses(rows)
    L += _winners(rows)
    L += _hazard_table(rows)
    L += ["", "## Per scenario", ""]
    per = _select(rows, pooled=False)
    L.append(markdown_table(per, ("scenario", "method", *SCORE_COLUMNS), ("scenario", "method", *SCORE_HEADERS)))
    if depth_rows:
        L += ["", *_depth(depth_rows, d["max_depth"])]
    if motion:
        L += ["", *_motion(motion)]
    return "\n".join(L) + "\n"
