"""Nearest-neighbour fill: each pixel takes the depth of the nearest LiDAR pixel (Euclidean)."""

from __future__ import annotations

import numpy as np
import torch
from scipy import ndimage
from torch import nn

from fusionnet.densify.patches import check_inputs, clean_sparse, half_in_float32


def nearest_fill(sparse_depth: torch.Tensor) -> torch.Tensor:
    """(B, 1, H, W) -> (B, 1, H, W): exact Euclidean nearest observed pixel (scipy EDT per frame).

    Frames with no observed pixel stay 0.
    """
    out = torch.zeros_like(sparse_depth)
    d = sparse_depth.detach().cpu().numpy()
    for b in range(d.shape[0]):  # frames, not pixels
        miss = d[b, 0] <= 0
        if miss.all():
            continue
        _, (ri, ci) = ndimage.distance_transform_edt(miss, return_indices=True)
        out[b, 0] = torch.from_numpy(np.ascontiguousarray(d[b, 0][ri, ci])).to(out)
    return out


def positive_or_nearest(out: torch.Tensor, sparse_depth: torch.Tensor) -> torch.Tensor:
    """``out`` (B, 1, H, W) with every depth <= 0 (impossible: a smoother's undershoot beyond a depth
    edge, a low-rank fit's clamp) replaced by the nearest return's depth (:func:`nearest_fill`); frames
    without returns stay 0 and frames without such pixels are returned unchanged.

    Example:
        >>> sparse = torch.zeros(1, 1, 1, 4); sparse[..., 0], sparse[..., 3] = 2.0, 5.0
        >>> positive_or_nearest(torch.tensor([[[[2.0, -1.0, 0.0, 5.0]]]]), sparse).tolist()
        [[[[2.0, 2.0, 5.0, 5.0]]]]
    """
    has = (sparse_depth > 0).flatten(1).any(1)[:, None, None, None]
    bad = (out <= 0) & has
    if not bool(bad.any()):
        return out
    return torch.where(bad, nearest_fill(sparse_depth), out)


class NearestDensifier(nn.Module):
    """Baseline: nearest-neighbour fill (no variance)."""

    @half_in_float32
    def forward(self, grey: torch.Tensor, sparse_depth: torch.Tensor):
        check_inputs(grey, sparse_depth)
        return nearest_fill(clean_sparse(sparse_depth)), None
