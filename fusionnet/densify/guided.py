"""Image-guided normalised convolution: a guided filter (He et al. 2010; guide = grey) applied to
the sparse depth map and to its validity mask, divided. Window means by integral images, so the
cost does not depend on the window size."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from fusionnet.checks import check_number
from fusionnet.densify.nearest import nearest_fill
from fusionnet.densify.patches import check_inputs, clean_sparse, half_in_float32
from fusionnet.features.windows import integral_image


def box_mean(x: torch.Tensor, radius: int) -> torch.Tensor:
    """Mean over the ``(2 radius + 1)^2`` window of every pixel of (B, C, H, W), reflect-padded
    (kornia's ``box_blur`` with ``border_type="reflect"``), by a 2-D integral image.

    Example:
        >>> box_mean(torch.ones(1, 1, 4, 5), 1).unique().tolist()
        [1.0]
    """
    if x.ndim != 4:
        raise ValueError(f"expected (B, C, H, W), got {tuple(x.shape)}")
    H, W = x.shape[-2:]
    if radius >= min(H, W):
        raise ValueError(f"radius {radius} needs an image larger than {radius} pixels, got {H}x{W}")
    s = integral_image(x, radius, mode="reflect")
    k = 2 * radius + 1
    tot = s[..., k:, k:] - s[..., :-k, k:] - s[..., k:, :-k] + s[..., :-k, :-k]
    return (tot / (k * k)).to(x.dtype)


def guided_filter(guide: torch.Tensor, x: torch.Tensor, radius: int, eps: float) -> torch.Tensor:
    """He's guided filter of (B, C, H, W) ``x`` with a (B, 1, H, W) ``guide``: per window the linear
    model ``x = a guide + b`` (regularised by ``eps`` in squared guide units), averaged. All
    channels share the guide's window statistics (one box pass per group of maps)."""
    C = x.shape[1]
    gi = box_mean(torch.cat((guide, guide * guide), 1), radius)
    mean_i, var_i = gi[:, :1], gi[:, 1:] - gi[:, :1] ** 2
    mx = box_mean(torch.cat((x, guide * x), 1), radius)
    mean_x, cov = mx[:, :C], mx[:, C:] - mean_i * mx[:, :C]
    a = cov / (var_i + eps)
    ab = box_mean(torch.cat((a, mean_x - a * mean_i), 1), radius)
    return ab[:, :C] * guide + ab[:, C:]


def _window_max(x: torch.Tensor, radius: int) -> torch.Tensor:
    """Separable (2 radius + 1)^2 window maximum (rows then columns)."""
    k = 2 * radius + 1
    x = F.max_pool2d(x, (1, k), 1, (0, radius))
    return F.max_pool2d(x, (k, 1), 1, (radius, 0))


def guided_fill(grey: torch.Tensor, sparse: torch.Tensor, radius: int = 15, eps: float = 1e-2, min_weight=1e-3):
    """Dense (B, 1, H, W) depth: ``guided(sparse) / guided(mask)`` where the filtered mask exceeds
    ``min_weight``, the nearest LiDAR pixel elsewhere (and wherever the ratio leaves the range of the
    window's data)."""
    check_inputs(grey, sparse)
    sparse = clean_sparse(sparse)
    mask = (sparse > 0).to(sparse.dtype)
    g = grey.to(sparse.dtype)
    both = guided_filter(g, torch.cat((sparse, mask), 1), radius, eps)  # the map and its mask at once
    num, den = both[:, :1], both[:, 1:]
    lo = -_window_max(-torch.where(mask > 0, sparse, torch.full_like(sparse, float("inf"))), radius)
    hi = _window_max(sparse, radius)
    out = num / den.clamp_min(min_weight)
    ok = (den > min_weight) & (out >= lo) & (out <= hi) & torch.isfinite(out)
    if bool(ok.all()):
        return out
    return torch.where(ok, out, nearest_fill(sparse))  # the exact distance transform only when needed


class GuidedDensifier(nn.Module):
    """Baseline: image-guided normalised convolution (no variance).

    Args:
        window: window size (odd, 31 = radius 15).
        eps: guided-filter regularisation in squared grey units.
    """

    def __init__(self, window: int = 31, eps: float = 1e-2):
        super().__init__()
        window = check_number("window", window, low=3, high=1001, integer=True)
        if window % 2 == 0:
            raise ValueError(f"window must be odd and >= 3, got {window}")
        eps = check_number("eps", eps, low=0, above=True)
        self.radius, self.eps = window // 2, float(eps)

    @half_in_float32
    def forward(self, grey: torch.Tensor, sparse_depth: torch.Tensor):
        return guided_fill(grey, sparse_depth, self.radius, self.eps), None
