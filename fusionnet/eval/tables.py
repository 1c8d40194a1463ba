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
