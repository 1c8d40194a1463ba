"""The one Markdown table writer of the evaluation outputs."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence


def fmt(v, digits: int = 3) -> str:
    """A table cell: floats with ``digits`` decimals (``nan`` for NaN), anything else as ``str``.

    Example:
        >>> fmt(0.12345), fmt(float("nan")), fmt(7), fmt(None)
        ('0.123', 'nan', '7', '')
    """
    if v is None:
        return ""
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.{digits}f}"
    return str(v)


def markdown_table(
    rows: Iterable[dict], columns: Sequence[str], headers: Sequence[str] | None = None, digits: dict | None = None
) -> str:
    """Rows (dicts) as a Markdown table of ``columns`` (missing keys are blank cells).

    Args:
        headers: column titles (default: the column keys).
        digits: decimals per column (default 3).

    Example:
        >>> print(markdown_table([{"a": 1, "b": 0.5}], ["a", "b"], ["A", "B"]))
        | A | B |
        |---|---|
        | 1 | 0.500 |
    """
    headers = list(headers or columns)
    if len(headers) != len(columns):
        raise ValueError(f"{len(headers)} headers for {len(columns)} columns")
    digits = digits or {}
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(columns)]
    for r in rows:
        lines.append("| " + " | ".join(fmt(r.get(c), digits.get(c, 3)) for c in columns) + " |")
    return "\n".join(lines)


SCORE_COLUMNS = ("accuracy", "precision", "tpr", "f1", "iou")
SCORE_HEADERS = ("accuracy", "precision", "TPR", "F1", "IoU")


def coverage_spread(rows: Iterable[dict], band: tuple[float, float] = (0.90, 0.98)) -> list[dict]:
    """Per method with intervals: how the per-frame ±1σ / ±2σ coverages spread (min, median, max
    over the frames) and the share of frames whose ±2σ coverage lies in ``band``.

    Example:
        >>> rows = [{"method": "g", "frame": f, "cov1": c1, "cov2": c2}
        ...         for f, c1, c2 in (("a", 0.6, 0.95), ("b", 0.7, 0.97), ("c", 0.5, 0.85))]
        >>> coverage_spread(rows)[0]["in_band"]
        0.6666666666666666
    """
    by: dict[str, list[tuple[float, float]]] = {}
    for r in rows:
        c1, c2 = r.get("cov1"), r.get("cov2")
        if r.get("frame") and isinstance(c2, float) and c2 == c2 and isinstance(c1, float):
            by.setdefault(str(r["method"]), []).append((c1, c2))
    out = []
    for method, vals in by.items():
        c1 = sorted(v[0] for v in vals)
        c2 = sorted(v[1] for v in vals)
        mid = len(c2) // 2
        out.append({"method": method, "frames": len(c2), "cov1_min": c1[0], "cov1_median": c1[mid],
                    "cov1_max": c1[-1], "cov2_min": c2[0], "cov2_median": c2[mid], "cov2_max": c2[-1],
                    "in_band": sum(band[0] <= c <= band[1] for c in c2) / len(c2)})  # fmt: skip
    return out


SPREAD_COLUMNS = ("method", "frames", "cov1_min", "cov1_median", "cov1_max", "cov2_min", "cov2_median", "cov2_max",
                  "in_band")  # fmt: skip
