"""Histogram of oriented gradients in torch, on kornia ops, batched over patches (SPEC §4).

Matches ``skimage.feature.hog`` (``orientations=9, pixels_per_cell=(8, 8), cells_per_block=(2, 2),
block_norm='L2-Hys'``) on each patch: central differences without normalisation and zero
gradient on the patch border, unsigned orientation in [0, 180) hard-binned, cell sums divided by
the cell area, blocks normalised with L2-Hys (clip 0.2, eps 1e-5).
"""

from __future__ import annotations

import kornia
import torch
import torch.nn.functional as F
from torch import nn


def extract_patches(image: torch.Tensor, size: int = 16) -> torch.Tensor:
    """Non-overlapping ``size`` x ``size`` patches of (B, 1, H, W) images -> (B * H//size * W//size, size, size),
    row-major per image; pixels beyond a whole number of patches are dropped."""
    if image.ndim != 4 or image.shape[1] != 1:
        raise ValueError(f"image must have shape (B, 1, H, W), got {tuple(image.shape)}")
    B, _, H, W = image.shape
    if H < size or W < size:
        raise ValueError(f"image {H}x{W} is smaller than one {size}x{size} patch")
    x = image[..., : H // size * size, : W // size * size]
    return x.unfold(2, size, size).unfold(3, size, size).reshape(-1, size, size)


def hog_patches(
    patches: torch.Tensor, orientations: int = 9, cell: int = 8, block: int = 2, eps: float = 1e-5
) -> torch.Tensor:
    """HOG descriptors of a batch of patches.

    Args:
        patches: (P, h, w) grey patches.
        orientations, cell, block: bins, pixels per cell side, cells per block side.

    Returns:
        (P, F) features, F = blocks * block^2 * orientations (36 for 16 x 16 patches).
    """
    if patches.ndim != 3:
        raise ValueError(f"patches must have shape (P, h, w), got {tuple(patches.shape)}")
    P, h, w = patches.shape
    ch, cw = h // cell, w // cell
    if ch < block or cw < block:
        raise ValueError(f"patch {h}x{w} holds fewer than {block}x{block} cells of {cell} px")
    x = patches[:, None]
    kx = torch.tensor([[[-1.0, 0.0, 1.0]]], dtype=x.dtype, device=x.device)
    g_col = kornia.filters.filter2d(x, kx, border_type="replicate")[:, 0]
    g_row = kornia.filters.filter2d(x, kx.transpose(1, 2), border_type="replicate")[:, 0]
    g_col[:, :, 0] = 0
    g_col[:, :, -1] = 0
    g_row[:, 0, :] = 0
    g_row[:, -1, :] = 0
    mag = torch.hypot(g_col, g_row)
    ori = torch.remainder(torch.rad2deg(torch.atan2(g_row, g_col)), 180.0)
    b = torch.floor(ori / (180.0 / orientations)).long().clamp_(0, orientations - 1)
    onehot = F.one_hot(b, orientations).to(x.dtype) * mag[..., None]  # (P, h, w, O)
    onehot = onehot[:, : ch * cell, : cw * cell]
    hist = onehot.reshape(P, ch, cell, cw, cell, orientations).sum((2, 4)) / (cell * cell)  # (P, ch, cw, O)
    blocks = hist.unfold(1, block, 1).unfold(2, block, 1)  # (P, bh, bw, O, block, block)
    blocks = blocks.permute(0, 1, 2, 4, 5, 3).reshape(P, ch - block + 1, cw - block + 1, -1)
    v = blocks / torch.sqrt((blocks * blocks).sum(-1, keepdim=True) + eps**2)
    v = v.clamp(max=0.2)
    v = v / torch.sqrt((v * v).sum(-1, keepdim=True) + eps**2)
    return v.reshape(P, -1)


class HOG(nn.Module):
    """Module form of :func:`hog_patches` applied to the 16 x 16 patches of (B, 1, H, W) images."""

    def __init__(self, patch: int = 16, orientations: int = 9, cell: int = 8, block: int = 2):
        super().__init__()
        self.patch, self.orientations, self.cell, self.block = patch, orientations, cell, block

    @property
    def n_features(self) -> int:
        n = self.patch // self.cell - self.block + 1
        return n * n * self.block * self.block * self.orientations

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """(B, 1, H, W) -> (B, H//patch, W//patch, F)."""
        B, _, H, W = image.shape
        f = hog_patches(extract_patches(image, self.patch), self.orientations, self.cell, self.block)
        return f.reshape(B, H // self.patch, W // self.patch, -1)
