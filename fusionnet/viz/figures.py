"""The evaluation figures (paper Figs. 9-11), written as PNG files."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch

from fusionnet.data.holdout import ring_holdout
from fusionnet.ogm.grid import FREE, OCCUPIED, GridSpec
from fusionnet.viz.images import colorize, legend, overlay_depth, save_rgb, with_colour_bar


def _label(img: np.ndarray, text: str) -> np.ndarray:
    """``img`` with ``text`` in white on a dark box at its top left (a thick outline drawn under thin
    text misreads: OpenCV 5's glyphs advance by stroke width, so the two strings drift apart)."""
    img = img.copy()
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)
    cv2.rectangle(img, (2, 2), (min(img.shape[1] - 1, 10 + w), 22 + base - 2), (0, 0, 0), -1)
    cv2.putText(img, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def fig9(path: Path, frame, depth: torch.Tensor, var: torch.Tensor | None, name: str = "gp") -> Path:
    """Aligned LiDAR points on the image | ``name``'s fused depth | its standard deviation (stacked vertically)."""
    valid = frame.gt_range > 0
    far = float(torch.quantile(frame.gt_range[valid], 0.95)) if valid.any() else 10.0
    panels = [
        with_colour_bar(
            _label(overlay_depth(frame.rgb, frame.sparse, far, 1), "LiDAR returns aligned to the image"), 0.0, far
        ),
        with_colour_bar(_label(colorize(depth, 0.0, far), f"fused depth ({name})"), 0.0, far),
    ]
    if var is not None:
        sd = var.clamp_min(0).sqrt()
        hi = float(torch.quantile(sd.flatten(), 0.98))
        panels.append(
            with_colour_bar(
                _label(colorize(sd, 0.0, hi, cv2.COLORMAP_INFERNO), f"{name} standard deviation"),
                0.0,
                hi,
                cmap=cv2.COLORMAP_INFERNO,
            )
        )
    return save_rgb(path, np.concatenate(panels, 0))


def grid_rgb(state: torch.Tensor, spec: GridSpec, blind: float | None = None, scale: int = 2) -> np.ndarray:
    """Occupancy grid as an image, robot forward = up, left = left: unknown grey, free white,
    occupied black; the blind-spot circle in red."""
    s = state.cpu().numpy()
    img: np.ndarray = np.full((*s.shape, 3), 128, np.uint8)
    img[s == FREE] = 255
    img[s == OCCUPIED] = 0
    img = img[::-1, ::-1].copy()  # rows: x decreasing (forward up); cols: y decreasing (left on the left)
    img = cv2.resize(img, (img.shape[1] * scale, img.shape[0] * scale), interpolation=cv2.INTER_NEAREST)
    c = img.shape[0] // 2
    cv2.circle(img, (c, c), 3, (0, 120, 255), -1)
    if blind:
        cv2.circle(img, (c, c), int(blind / spec.resolution * scale), (220, 0, 0), 1)
    return img


def fig10(path: Path, grids: dict[str, torch.Tensor], spec: GridSpec, blind: float) -> Path:
    """Occupancy grids side by side, e.g. LiDAR | image | conservative fusion | uncertainty-aware fusion."""
    if not grids:
        raise ValueError("fig10 needs at least one grid")
    panels = [_label(grid_rgb(g, spec, blind), t) for t, g in grids.items()]
    sep = np.full((panels[0].shape[0], 4, 3), 60, np.uint8)
    out = panels[0]
    for p in panels[1:]:
        out = np.concatenate([out, sep, p], 1)
    key = [("free", (255, 255, 255)), ("occupied", (0, 0, 0)), ("unknown", (128, 128, 128)),
           ("blind spot", (220, 0, 0)), ("robot (up: forward)", (0, 120, 255))]  # fmt: skip
    return save_rgb(path, np.concatenate([out, legend(out.shape[0], key, 150)], 1))


def fig11(path: Path, rgb: np.ndarray, masks: dict[str, torch.Tensor]) -> Path:
    """Free space (green) over the image, one panel per method."""
    panels = []
    for name, m in masks.items():
        img = rgb.astype(np.float32)
        mm = m.cpu().numpy().astype(bool)
        img[mm] = 0.45 * img[mm] + 0.55 * np.array([0, 255, 0], np.float32)
        panels.append(_label(img.astype(np.uint8), name))
    out = np.concatenate(panels, 0)
    return save_rgb(path, np.concatenate([out, legend(out.shape[0], [("called free", (115, 255, 115))], 100)], 1))


def fig_real(path: Path, frame, densifier, keep_every: int, offset: int = 0) -> Path:
    """A real frame under beam hold-out: kept returns on the image | densified depth | standard
    deviation | absolute error at the held-out returns (dots, 0..2 m)."""

    split = ring_holdout(frame, keep_every, offset)
    grey = frame.grey[None, None]
    with torch.inference_mode():
        depth, var = densifier(grey, split.sparse[None, None])
    depth = depth[0, 0]
    phase = f" (rings {offset} mod {keep_every})" if offset else ""
    far = float(torch.quantile(split.sparse[split.sparse > 0], 0.95)) if (split.sparse > 0).any() else 30.0
    panels = [
        with_colour_bar(
            _label(overlay_depth(frame.image, split.sparse, far, 1), f"input: 1 ring in {keep_every}{phase}"), 0.0, far
        ),
        with_colour_bar(_label(colorize(depth, 0.0, far), "densified depth"), 0.0, far),
    ]
    if var is not None:
        sd = var[0, 0].clamp_min(0).sqrt()
        hi = float(torch.quantile(sd.flatten(), 0.98))
        panels.append(
            with_colour_bar(
                _label(colorize(sd, 0.0, hi, cv2.COLORMAP_INFERNO), "standard deviation"),
                0.0,
                hi,
                cmap=cv2.COLORMAP_INFERNO,
            )
        )
    err = torch.where(split.target > 0, (depth - split.target).abs(), torch.zeros_like(depth))
    hit = (split.target > 0).numpy().astype(np.uint8)
    k = np.ones((5, 5), np.uint8)
    grown = cv2.dilate(hit, k) > 0
    err_img = cv2.dilate(err.numpy().astype(np.float32), k)  # max error in the neighbourhood
    dots = (frame.image.astype(np.float32) * 0.3).astype(np.uint8)
    dots[grown] = colorize(np.clip(err_img, 0, 2.0), 0.0, 2.0)[grown]
    panels.append(with_colour_bar(_label(dots, "|error| at held-out returns"), 0.0, 2.0))
    h, w = panels[0].shape[:2]
    small = [cv2.resize(p, (w // 2, h // 2), interpolation=cv2.INTER_AREA) for p in panels]
    while len(small) < 4:
        small.append(np.zeros_like(small[0]))
    return save_rgb(path, np.concatenate([np.concatenate(small[:2], 1), np.concatenate(small[2:], 1)], 0))


def write_preview(path: Path, frame) -> Path:
    """Image + LiDAR overlay | GT depth | GT free-space mask of a frame with ground truth, side by
    side (half resolution each)."""
    rgb, sparse, gt_range, gt_free = frame.rgb, frame.sparse, frame.gt_range, frame.gt_free
    far = float(torch.quantile(gt_range[gt_range > 0], 0.95)) if (gt_range > 0).any() else 10.0
    over = overlay_depth(rgb, sparse, max_depth=far, radius=1)
    depth = colorize(gt_range, 0.0, far, invalid=(gt_range <= 0).numpy())
    free = np.repeat((gt_free.numpy()[..., None] * 255).astype(np.uint8), 3, 2)
    h, w = rgb.shape[:2]
    panels = [cv2.resize(p, (w // 2, h // 2), interpolation=cv2.INTER_AREA) for p in (over, depth, free)]
    return save_rgb(path, np.concatenate(panels, 1))
