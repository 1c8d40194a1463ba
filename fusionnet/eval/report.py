"""The Markdown report of the scenario evaluation (results.md), built with the one table writer."""

from __future__ import annotations

from omegaconf import DictConfig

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
    return [
        f"## Depth and uncertainty (pixels with ground truth < {max_depth} m)",
        "",
        markdown_table(depth_rows, cols, heads, {"ms": 0}),
    ]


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


def scenario_markdown(rows, depth_rows, motion, runtime: float, cfg: DictConfig) -> str:
    """Table 1 (depth-based FSD per densifier, pooled, paper alongside), every method within the
    LiDAR band and over the whole image, per scenario, depth / uncertainty and the motion table."""
    d = cfg.data
    L = [
        "# fusionnet evaluation",
        "",
        f"Scenarios {list(d.scenarios)}, {d.width}x{d.height}, {d.frames} test frames each (test seed "
        f"{d.test_seed}; training seed {d.train_seed}). Runtime {runtime:.0f} s.",
        "",
        *_table1(rows),
    ]
    L += ["", "## All methods (all scenarios pooled), per region", ""]
    cols = ("method", *SCORE_COLUMNS, "hazards", "hazard_recall")
    heads = ("method", *SCORE_HEADERS, "hazards", "hazard recall")
    for region, title in REGION_TITLES.items():
        sel = _select(rows, region=region)
        if sel:
            L += [f"### {title}", "", markdown_table(sel, cols, heads), ""]
    L += _hazard_table(rows)
    L += ["", "## Per scenario", ""]
    per = _select(rows, pooled=False)
    L.append(markdown_table(per, ("scenario", "method", *SCORE_COLUMNS), ("scenario", "method", *SCORE_HEADERS)))
    if depth_rows:
        L += ["", *_depth(depth_rows, cfg.eval.max_depth)]
    if motion:
        L += ["", *_motion(motion)]
    return "\n".join(L) + "\n"
