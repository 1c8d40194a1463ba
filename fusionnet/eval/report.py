"""The Markdown report of the scenario evaluation (results.md), built with the one table writer."""

from __future__ import annotations

from omegaconf import DictConfig

from fusionnet.eval.tables import SCORE_COLUMNS, SCORE_HEADERS, markdown_table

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
    band = _select(rows, region="lidar_band")
    if band:
        L += [
            "",
            "### The same within the LiDAR's vertical field of view (camera latitude -15..+15 deg)",
            "",
            "Below it the floor lies in the LiDAR's blind spot, where no densifier has data nearby.",
            "",
            markdown_table(band, ("method", *SCORE_COLUMNS), ("method", *SCORE_HEADERS)),
        ]
    L += ["", "## All methods (all scenarios pooled)", ""]
    L.append(markdown_table(_select(rows), ("method", *SCORE_COLUMNS), ("method", *SCORE_HEADERS)))
    L += ["", "## Per scenario", ""]
    per = _select(rows, pooled=False)
    L.append(markdown_table(per, ("scenario", "method", *SCORE_COLUMNS), ("scenario", "method", *SCORE_HEADERS)))
    if depth_rows:
        L += ["", *_depth(depth_rows, cfg.eval.max_depth)]
    if motion:
        L += ["", *_motion(motion)]
    return "\n".join(L) + "\n"
