"""Hand-drawn free-space labels of an image: polygons of floor a robot may drive on (``free``) and
of what it may not (``not_free``), the rest unlabelled; scored against a free-space mask.

File (JSON)::

    {"format": "fusionnet-labels", "width": W, "height": H,
     "free": [[[x, y], ...], ...], "not_free": [[[x, y], ...], ...]}
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from fusionnet.data.readers.cloud import read_json

FORMAT = "fusionnet-labels"


@dataclass
class RegionLabels:
    """``free`` and ``not_free`` (H, W) bool masks (never both; neither: unlabelled)."""

    free: np.ndarray
    not_free: np.ndarray
    source: str = ""

    def score(self, free) -> dict[str, float]:
        """A free-space mask (H, W) on the labelled pixels: accuracy, the share of labelled free
        pixels called free (``free_recall``), of labelled obstacle pixels called not free
        (``obstacle_recall``), and the pixel counts."""
        pred = torch.as_tensor(free).cpu().numpy().astype(bool)
        if pred.shape != self.free.shape:
            raise ValueError(f"{self.source}: labels are {self.free.shape[::-1]} (W, H), the mask {pred.shape[::-1]}")
        nf, no = int(self.free.sum()), int(self.not_free.sum())
        hit_f, hit_o = int((pred & self.free).sum()), int((~pred & self.not_free).sum())
        return {"accuracy": (hit_f + hit_o) / max(nf + no, 1), "free_recall": hit_f / max(nf, 1),
                "obstacle_recall": hit_o / max(no, 1), "free_pixels": nf, "obstacle_pixels": no}  # fmt: skip


def _polygons(value, key: str, where: str, w: int, h: int) -> list[np.ndarray]:
    if not isinstance(value, list):
        raise ValueError(f"{where}: {key!r} must be a list of polygons, got {type(value).__name__}")
    out = []
    for k, poly in enumerate(value):
        try:
            p = np.asarray(poly, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: {key}[{k}] is not a list of [x, y] points") from None
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3 or not np.isfinite(p).all():
            raise ValueError(f"{where}: {key}[{k}] must be at least 3 finite [x, y] points, got shape {p.shape}")
        if (p[:, 0] < 0).any() or (p[:, 0] > w).any() or (p[:, 1] < 0).any() or (p[:, 1] > h).any():
            raise ValueError(f"{where}: {key}[{k}] leaves the {w} x {h} image")
        out.append(np.round(p).astype(np.int32))
    return out


def read_region_labels(path: str | Path) -> RegionLabels:
    """The labels of a ``fusionnet-labels`` JSON file; anything malformed is a ValueError naming the
    file and the key, overlapping free / not-free polygons included."""
    path = Path(path)
    d = read_json(path, "labels file")
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise ValueError(f'{path}: not a {FORMAT} file (needs "format": "{FORMAT}")')
    for k in ("width", "height"):
        v = d.get(k)
        if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
            raise ValueError(f"{path}: {k!r} must be a positive whole number of pixels, got {v!r:.80}")
    w, h = d["width"], d["height"]
    masks = {}
    for key in ("free", "not_free"):
        m = np.zeros((h, w), np.uint8)
        cv2.fillPoly(m, _polygons(d.get(key, []), key, str(path), w, h), 1)
        masks[key] = m.astype(bool)
    if (masks["free"] & masks["not_free"]).any():
        raise ValueError(f"{path}: free and not_free polygons overlap")
    return RegionLabels(masks["free"], masks["not_free"], str(path))
