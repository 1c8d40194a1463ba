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
