"""Bar charts of scores (OpenCV only: no plotting library), for the sweep report."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from fusionnet.viz.images import save_rgb

PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
           (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))  # fmt: skip


def _text(img, s: str, x: int, y: int, scale: float = 0.45, colour=(0, 0, 0)) -> None:
    cv2.putText(img, s, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)


def score_bars(
    path: str | Path, rows: list[dict], jobs: list[str], scores: tuple[str, ...], methods: list[str]
) -> Path:
    """One panel per score that some row has: per method a group of bars, one per job (coloured,
    with a legend); ``rows`` carry ``job``, ``method`` and the scores (in [0, 1]; a missing or NaN
    value: no bar)."""
    scores = tuple(s for s in scores if any(isinstance(r.get(s), int | float) for r in rows)) or scores[:1]
    bar, gap, pad, ph = 12, 14, 150, 220
    group = max(bar * len(jobs) + gap, 130)  # room for the method's name under its group
    width = max(pad + group * len(methods) + 20, 640)
    height = 40 + len(scores) * (ph + 40) + 22 * len(jobs) + 10
    img = np.full((height, width, 3), 255, np.uint8)
    value = {(r["job"], r["method"]): r for r in rows}
    for si, score in enumerate(scores):
        top = 30 + si * (ph + 40)
        _text(img, score.replace("_", " "), 10, top - 8, 0.55)
        for tick in (0.0, 0.5, 1.0):
            y = top + int((1 - tick) * ph)
            cv2.line(img, (pad - 5, y), (width - 10, y), (220, 220, 220), 1)
            _text(img, f"{tick:.1f}", pad - 40, y + 4, 0.4)
        for mi, m in enumerate(methods):
            x0 = pad + mi * group
            if si == len(scores) - 1:
                _text(img, m if len(m) <= 22 else m[:21] + ".", x0, top + ph + 16, 0.35)
            for ji, j in enumerate(jobs):
                v = value.get((j, m), {}).get(score)
                if not isinstance(v, int | float) or not math.isfinite(v):
                    continue
                y = top + int((1 - min(max(float(v), 0.0), 1.0)) * ph)
                cv2.rectangle(
                    img, (x0 + ji * bar, y), (x0 + (ji + 1) * bar - 2, top + ph), PALETTE[ji % len(PALETTE)], -1
                )
    y = 40 + len(scores) * (ph + 40)
    for ji, j in enumerate(jobs):
        cv2.rectangle(img, (10, y + 22 * ji - 10), (24, y + 22 * ji + 2), PALETTE[ji % len(PALETTE)], -1)
        _text(img, j[:120], 32, y + 22 * ji, 0.45)
    return save_rgb(path, img)
