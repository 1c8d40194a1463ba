"""Classical morphological depth completion (Ku, Harakeh, Waslander 2018, "IP-Basic" fast fill), OpenCV."""

from __future__ import annotations

import cv2
import numpy as np
import torch
from torch import nn

from fusionnet.densify.nearest import nearest_fill
from fusionnet.densify.patches import check_inputs, clean_sparse, half_in_float32

FULL_5 = np.ones((5, 5), np.uint8)
FULL_7 = np.ones((7, 7), np.uint8)
FULL_31 = np.ones((31, 31), np.uint8)
DIAMOND_5 = np.array([[0, 0, 1, 0, 0], [0, 1, 1, 1, 0], [1, 1, 1, 1, 1], [0, 1, 1, 1, 0], [0, 0, 1, 0, 0]], np.uint8)


def ip_basic_fill(depth: np.ndarray, max_depth: float = 100.0, extrapolate: bool = True) -> np.ndarray:
    """IP-Basic fast fill of one (H, W) float32 depth map (0 = missing).

    Steps: invert (``max_depth - d``, so dilation favours near points), diamond dilation,
    closing, 7x7 hole fill, optional extrapolation (each column's top value upwards, then a
    31x31 fill), nearest fill of what is still empty, median blur, Gaussian blur of valid pixels,
    invert back. The output is dense.
    """
    d: np.ndarray = depth.astype(np.float32).copy()
    valid = d > 0.1
    d[valid] = max_depth - d[valid]
    d = cv2.dilate(d, DIAMOND_5)
    d = cv2.morphologyEx(d, cv2.MORPH_CLOSE, FULL_5)
    empty = d < 0.1
    dil = cv2.dilate(d, FULL_7)
    d[empty] = dil[empty]
    if extrapolate:
        valid = d > 0.1
        H = d.shape[0]
        top = np.where(valid.any(0), valid.argmax(0), H)
        top_val = d[np.minimum(top, H - 1), np.arange(d.shape[1])]
        above = np.arange(H)[:, None] < top[None, :]
        d = np.where(above & (top < H)[None, :], top_val[None, :], d)
        empty = d < 0.1
        dil = cv2.dilate(d, FULL_31)
        d[empty] = dil[empty]
    empty = d < 0.1
    if empty.any() and (~empty).any():
        # holes larger than the 31x31 fill (e.g. the floor inside a LiDAR's blind spot at the
        # bottom of a wide-angle image): nearest filled value, so the blurs below never mix in zeros
        from scipy import ndimage

        _, (ri, ci) = ndimage.distance_transform_edt(empty, return_indices=True)
        d = d[ri, ci]
    d = cv2.medianBlur(d, 5)
    valid = d > 0.1
    blur = cv2.GaussianBlur(d, (5, 5), 0)
    d[valid] = blur[valid]
    valid = d > 0.1
    d[valid] = max_depth - d[valid]
    d[~valid] = 0
    return d


class MorphologicalDensifier(nn.Module):
    """Baseline: IP-Basic morphological completion (no variance).

    Args:
        max_depth: the inversion depth (m); None sizes it to the data: ``max(100, 1.01 max + 1)``
            per batch, so a 64-beam outdoor sweep (returns up to 120-230 m) works.
    """

    def __init__(self, max_depth: float | None = None, extrapolate: bool = True):
        super().__init__()
        self.max_depth = None if max_depth is None else float(max_depth)
        self.extrapolate = bool(extrapolate)

    @half_in_float32
    def forward(self, grey: torch.Tensor, sparse_depth: torch.Tensor):
        check_inputs(grey, sparse_depth)
        sparse_depth = clean_sparse(sparse_depth)
        top = float(sparse_depth.max()) if sparse_depth.numel() else 0.0
        max_depth = max(100.0, 1.01 * top + 1.0) if self.max_depth is None else self.max_depth
        if top >= max_depth:
            raise ValueError(f"depths >= max_depth ({max_depth} m) cannot be inverted; raise max_depth or use null")
        arr = sparse_depth.detach().cpu().numpy()
        out = np.stack([ip_basic_fill(arr[b, 0], max_depth, self.extrapolate) for b in range(arr.shape[0])])
        res = torch.from_numpy(out)[:, None].to(sparse_depth)
        hole = (res <= 0) & (sparse_depth.amax((1, 2, 3), keepdim=True) > 0)
        if hole.any():
            res = torch.where(hole, nearest_fill(res), res)
        return res, None
