"""Image-guided fills of the depth-completion literature, as peers of the GP:

* :func:`colorization_fill` -- Levin, Lischinski and Weiss's colorization (SIGGRAPH 2004) used to
  complete depth (Silberman et al.'s NYU Depth v2 toolbox): every pixel without data is the
  affinity-weighted mean of its 3 x 3 neighbours, ``w_rs ~ exp(-(I_r - I_s)^2 / c_r)`` with
  ``c_r`` 0.6 times the grey-level variance of the window, raised so that the most similar
  neighbour keeps a weight of at least 0.01 and to at least ``min_var`` (the toolbox's rule), and
  pixels with data keep it: one sparse linear system over the whole image, solved directly
  (SciPy's SuperLU). Built vectorised, no loop over pixels.
* :func:`joint_bilateral_fill` -- normalised convolution with a joint bilateral kernel (spatial
  Gaussian x grey-level Gaussian of the guide): ``sum_q w_pq m_q d_q / sum_q w_pq m_q`` over a
  square window; pixels whose window holds no data take the nearest return's depth.

Neither gives a variance.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from scipy.sparse import csr_matrix
from scipy.sparse.linalg import spsolve
from torch import nn

from fusionnet.checks import check_number
from fusionnet.densify.nearest import nearest_fill
from fusionnet.densify.patches import check_inputs, clean_sparse, half_in_float32


def colorization_system(grey: np.ndarray, known: np.ndarray, min_var: float = 2e-6):
    """The sparse system ``A x = b`` of :func:`colorization_fill` for one (H, W) image: ``A``
    (H W x H W) CSR and the row mask of the known pixels (their rows are the identity)."""
    H, W = grey.shape
    g = grey.astype(np.float64)
    idx = np.arange(H * W).reshape(H, W)
    pad_g = np.pad(g, 1, constant_values=np.nan)
    pad_i = np.pad(idx, 1, constant_values=-1)
    offs = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1)]
    win_g = np.stack([pad_g[1 + dy : 1 + dy + H, 1 + dx : 1 + dx + W] for dy, dx in offs])  # (9, H, W)
    win_i = np.stack([pad_i[1 + dy : 1 + dy + H, 1 + dx : 1 + dx + W] for dy, dx in offs])
    inside = win_i >= 0
    n = inside.sum(0)
    mean = np.where(inside, win_g, 0).sum(0) / n
    var = np.where(inside, (win_g - mean) ** 2, 0).sum(0) / n * 0.6
    centre = 4
    nb = inside.copy()
    nb[centre] = False
    sq = np.where(nb, (win_g - g[None]) ** 2, np.inf)
    var = np.maximum(np.maximum(var, sq.min(0) / -np.log(0.01)), min_var)
    w = np.where(nb, np.exp(-np.where(nb, sq, 0.0) / var[None]), 0.0)
    w = w / w.sum(0, keepdims=True)
    unknown = ~known.reshape(H, W)
    rows_nb = np.broadcast_to(idx, win_i.shape)[nb & unknown[None]]
    cols_nb = win_i[nb & unknown[None]]
    vals_nb = -w[nb & unknown[None]]
    rows = np.concatenate([idx.ravel(), rows_nb])
    cols = np.concatenate([idx.ravel(), cols_nb])
    vals = np.concatenate([np.ones(H * W), vals_nb])
    return csr_matrix((vals, (rows, cols)), shape=(H * W, H * W)), known.reshape(-1)


def colorization_fill(grey: torch.Tensor, sparse: torch.Tensor, min_var: float = 2e-6) -> torch.Tensor:
    """Levin et al.'s colorization fill of (B, 1, H, W) sparse depth (0 = no data) guided by (B, 1,
    H, W) grey; frames are solved one at a time (one direct sparse solve each). A frame without data
    stays 0.

    Example:
        >>> g = torch.zeros(1, 1, 4, 6); s = torch.zeros(1, 1, 4, 6); s[..., 1, 1] = 2.0
        >>> bool(torch.allclose(colorization_fill(g, s), torch.full_like(s, 2.0)))
        True
    """
    check_inputs(grey, sparse)
    sparse = clean_sparse(sparse)
    out = torch.zeros_like(sparse)
    for b in range(sparse.shape[0]):  # frames, not pixels
        d = sparse[b, 0].detach().cpu().double().numpy()
        known = d > 0
        if not known.any():
            continue
        A, k = colorization_system(grey[b, 0].detach().cpu().numpy(), known, min_var)
        x = spsolve(A.tocsc(), np.where(k, d.reshape(-1), 0.0))
        out[b, 0] = torch.from_numpy(x.reshape(d.shape)).to(out)
    return out


class ColorizationDensifier(nn.Module):
    """``densifier=colorization``: :func:`colorization_fill` (no variance).

    Args:
        min_var: floor of the window's grey-level variance (squared grey units in [0, 1]).
    """

    def __init__(self, min_var: float = 2e-6):
        super().__init__()
        self.min_var = float(check_number("min_var", min_var, low=0, above=True))

    @half_in_float32
    def forward(self, grey: torch.Tensor, sparse_depth: torch.Tensor):
        return colorization_fill(grey, sparse_depth, self.min_var), None


def joint_bilateral_fill(
    grey: torch.Tensor, sparse: torch.Tensor, radius: int = 7, sigma_s: float = 4.0, sigma_r: float = 0.1
) -> torch.Tensor:
    """Joint bilateral normalised convolution of (B, 1, H, W) sparse depth guided by grey (module
    doc); the window is ``(2 radius + 1)^2`` pixels, processed in blocks of rows to bound memory."""
    check_inputs(grey, sparse)
    sparse = clean_sparse(sparse)
    B, _, H, W = sparse.shape
    k = 2 * radius + 1
    dt = sparse.dtype
    yy, xx = torch.meshgrid(torch.arange(k, dtype=dt, device=sparse.device) - radius,
                            torch.arange(k, dtype=dt, device=sparse.device) - radius, indexing="ij")  # fmt: skip
    spatial = torch.exp(-(yy**2 + xx**2) / (2 * sigma_s**2)).reshape(1, k * k, 1)
    mask = (sparse > 0).to(dt)
    out = torch.empty_like(sparse)
    step = max(1, (1 << 22) // (k * k * W * B))  # rows per block: about 4M window entries
    pad = (radius, radius, radius, radius)
    gp, dp, mp = (F.pad(t, pad) for t in (grey.to(dt), sparse * mask, mask))
    for r0 in range(0, H, step):  # blocks of rows, each vectorised over its pixels and windows
        r1 = min(H, r0 + step)
        sl = slice(r0, r1 + 2 * radius)
        g_win = F.unfold(gp[..., sl, :], k)  # (B, k*k, rows*W)
        d_win = F.unfold(dp[..., sl, :], k)
        m_win = F.unfold(mp[..., sl, :], k)
        centre = grey[..., r0:r1, :].reshape(B, 1, -1).to(dt)
        w = spatial * torch.exp(-((g_win - centre) ** 2) / (2 * sigma_r**2)) * m_win
        num, den = (w * d_win).sum(1), w.sum(1)
        out[:, 0, r0:r1, :] = torch.where(den > 1e-12, num / den.clamp_min(1e-12), torch.zeros_like(num)).view(
            B, r1 - r0, W
        )
    empty = out <= 0
    if bool(empty.any()):  # windows without data: the nearest return
        out = torch.where(empty, nearest_fill(sparse), out)
    return out


class JointBilateralDensifier(nn.Module):
    """``densifier=joint_bilateral``: :func:`joint_bilateral_fill` (no variance).

    Args:
        window: the square window's side (odd, pixels). sigma_s: spatial Gaussian (pixels).
        sigma_r: grey-level Gaussian (grey units in [0, 1]).
    """

    def __init__(self, window: int = 15, sigma_s: float = 4.0, sigma_r: float = 0.1):
        super().__init__()
        window = check_number("window", window, low=3, high=101, integer=True)
        if window % 2 == 0:
            raise ValueError(f"window must be odd, got {window}")
        self.radius = window // 2
        self.sigma_s = float(check_number("sigma_s", sigma_s, low=0, above=True))
        self.sigma_r = float(check_number("sigma_r", sigma_r, low=0, above=True))

    @half_in_float32
    def forward(self, grey: torch.Tensor, sparse_depth: torch.Tensor):
        return joint_bilateral_fill(grey, sparse_depth, self.radius, self.sigma_s, self.sigma_r), None


__all__ = [
    "ColorizationDensifier",
    "JointBilateralDensifier",
    "colorization_fill",
    "colorization_system",
    "joint_bilateral_fill",
]
