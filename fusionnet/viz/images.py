"""Figure helpers: LiDAR overlays, depth and variance maps (uint8 RGB arrays, written with OpenCV)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch


def colorize(
    values: np.ndarray | torch.Tensor,
    vmin: float | None = None,
    vmax: float | None = None,
    cmap: int = cv2.COLORMAP_TURBO,
    invalid: np.ndarray | None = None,
) -> np.ndarray:
    """Map a 2-D array to RGB uint8 with an OpenCV colour map (near = blue ... far = red for TURBO).

    Pixels where ``invalid`` is True (or non-finite) are black.
    """
    v = values.detach().cpu().numpy() if isinstance(values, torch.Tensor) else np.asarray(values)
    v = v.astype(np.float64)
    bad = ~np.isfinite(v) if invalid is None else (np.asarray(invalid) | ~np.isfinite(v))
    good = v[~bad]
    lo = float(np.min(good)) if vmin is None and good.size else (vmin or 0.0)
    hi = float(np.max(good)) if vmax is None and good.size else (vmax if vmax is not None else 1.0)
    t = np.clip((v - lo) / max(hi - lo, 1e-12), 0, 1)
    rgb = cv2.applyColorMap((np.nan_to_num(t) * 255).astype(np.uint8), cmap)[..., ::-1].copy()
    rgb[bad] = 0
    return rgb


def overlay_depth(
    image: np.ndarray, depth: torch.Tensor | np.ndarray, max_depth: float | None = None, radius: int = 2
) -> np.ndarray:
    """Draw the non-zero pixels of a sparse depth map on an RGB image, coloured by depth.

    Args:
        image: (H, W, 3) uint8 RGB (grey (H, W) also accepted).
        depth: (H, W), 0 = no return.
        max_depth: the far end of the colour scale (default: 95th percentile of the returns).
        radius: dot radius in pixels.
    """
    d = depth.detach().cpu().numpy() if isinstance(depth, torch.Tensor) else np.asarray(depth)
    img = np.asarray(image)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, 2)
    if img.dtype != np.uint8:
        img = (np.clip(img, 0, 1) * 255).astype(np.uint8)
    out = (img.astype(np.float32) * 0.6).astype(np.uint8)
    hit = d > 0
    if not hit.any():
        return out
    hi = max_depth if max_depth is not None else float(np.percentile(d[hit], 95))
    # grow each return to a disc; where discs overlap the nearer return wins (min filter)
    far = np.where(hit, d, np.inf).astype(np.float32)
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    grown = cv2.erode(far, k, borderType=cv2.BORDER_REPLICATE) if radius > 0 else far
    mask = np.isfinite(grown)
    colours = colorize(np.where(mask, grown, 0.0), 0.0, hi)
    out[mask] = colours[mask]
    return out


def save_rgb(path: str | Path, rgb: np.ndarray) -> Path:
    """Write an RGB uint8 image (creating folders)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), np.ascontiguousarray(rgb[..., ::-1])):
        raise OSError(f"could not write {path}")
    return path


def colour_bar(
    height: int, lo: float, hi: float, unit: str = "m", cmap: int = cv2.COLORMAP_TURBO, width: int = 64
) -> np.ndarray:
    """A vertical colour bar (height, width, 3) uint8 for :func:`colorize`'s ``lo .. hi`` with the
    same colour map: ``hi`` at the top, ``lo`` at the bottom, three labelled ticks, dark background.

    Example:
        >>> colour_bar(100, 0.0, 10.0).shape
        (100, 64, 3)
    """
    if height < 20:
        raise ValueError(f"a colour bar needs at least 20 rows, got {height}")
    out: np.ndarray = np.full((height, width, 3), 30, np.uint8)
    top, bottom = 8, height - 8
    ramp = np.linspace(1.0, 0.0, bottom - top)[:, None].repeat(12, 1)
    out[top:bottom, 4:16] = cv2.applyColorMap((ramp * 255).astype(np.uint8), cmap)[..., ::-1]
    for frac in (0.0, 0.5, 1.0):
        y = int(round(bottom - 1 - frac * (bottom - top - 1)))
        v = lo + frac * (hi - lo)
        cv2.line(out, (16, y), (19, y), (255, 255, 255), 1)
        text = f"{v:.2g} {unit}".strip()
        cv2.putText(
            out,
            text,
            (21, min(max(y + 4, 10), height - 2)),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.33,
            (255, 255, 255),
            1,
            cv2.LINE_AA,
        )
    return out


def with_colour_bar(
    panel: np.ndarray, lo: float, hi: float, unit: str = "m", cmap: int = cv2.COLORMAP_TURBO
) -> np.ndarray:
    """``panel`` with :func:`colour_bar` of ``lo .. hi`` on its right."""
    return np.concatenate([panel, colour_bar(panel.shape[0], lo, hi, unit, cmap)], 1)


def legend(height: int, entries: list[tuple[str, tuple[int, int, int]]], width: int = 120) -> np.ndarray:
    """A key (height, width, 3) uint8: one coloured swatch and its name per entry, dark background."""
    out: np.ndarray = np.full((height, width, 3), 30, np.uint8)
    for k, (name, colour) in enumerate(entries):
        y = 10 + 18 * k
        if y + 10 > height:
            raise ValueError(f"{len(entries)} legend entries do not fit in {height} rows")
        cv2.rectangle(out, (6, y), (18, y + 10), tuple(int(c) for c in colour), -1)
        cv2.rectangle(out, (6, y), (18, y + 10), (160, 160, 160), 1)
        cv2.putText(out, name, (24, y + 9), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (255, 255, 255), 1, cv2.LINE_AA)
    return out
