"""Robust DCT-based smoothing of gridded data with missing values (Garcia 2010, "smoothn").

Penalised least squares ``min_z ||W^(1/2) (y - z)||^2 + s ||D z||^2`` solved in the DCT domain,
where ``D`` is the second-difference operator: ``z = IDCT(Gamma * DCT(W (y - z) + z))`` iterated,
``Gamma = 1 / (1 + s Lambda^2)``, ``Lambda`` the eigenvalues of ``D``. Missing pixels have weight
0; robust bisquare weights down-weight outliers; ``s`` is fixed or chosen by generalised
cross-validation (GCV).

Convention: ``s`` is Garcia's (``Gamma = 1 / (1 + s Lambda^2)``). openpiv's ``smoothn`` writes
``Gamma = 1 / (1 + (s Lambda)^2)``, so its ``s`` is the square root of ours.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from fusionnet.checks import check_number
from fusionnet.densify.dct import (
    BLOCKED_MIN,
    _use_matrix,
    block_order,
    dct2,
    dct2_blocked,
    dct_matrix,
    idct2,
    idct2_blocked,
)
from fusionnet.densify.nearest import nearest_fill, positive_or_nearest
from fusionnet.densify.patches import check_inputs, clean_sparse, half_in_float32


def _lambda(h: int, w: int, dtype, device) -> torch.Tensor:
    lr = -2 + 2 * torch.cos(math.pi * torch.arange(h, dtype=dtype, device=device) / h)
    lc = -2 + 2 * torch.cos(math.pi * torch.arange(w, dtype=dtype, device=device) / w)
    return lr[:, None] + lc[None, :]


def _transforms(lam2: torch.Tensor):
    """The 2-D DCT pair smoothn iterates with and ``Lambda^2`` in its coefficient order: the
    blocked transforms (``Lambda`` permuted alike) on maps of at least ``BLOCKED_MIN`` pixels."""
    H, W = lam2.shape
    if H * W < BLOCKED_MIN:
        return dct2, idct2, lam2
    return dct2_blocked, idct2_blocked, lam2[block_order(H, lam2.device)][:, block_order(W, lam2.device)]


def _bisquare(r: torch.Tensor, w: torch.Tensor, h: float) -> torch.Tensor:
    obs = w > 0
    rr = r[obs]
    mad = (rr - rr.median()).abs().median().clamp_min(1e-12)
    u = (r / (1.4826 * mad * math.sqrt(max(1 - h, 1e-6)))).abs()
    return torch.where(u < 4.685, (1 - (u / 4.685) ** 2) ** 2, torch.zeros_like(u)) * obs


def robust_weights(y: torch.Tensor, z: torch.Tensor, w: torch.Tensor, s: float) -> torch.Tensor:
    """``w`` times the bisquare weights of the residuals ``y - z`` (Garcia's robust step, with the
    leverage ``h`` of smoothing ``s``)."""
    h = math.sqrt(1 + 16 * s)
    return w * _bisquare(y - z, w, math.sqrt(1 + h) / math.sqrt(2) / h)


def smoothn(
    y: torch.Tensor,
    weights: torch.Tensor,
    s: float | None = None,
    robust: bool = False,
    max_iter: int = 100,
    tol: float = 1e-3,
    z0: torch.Tensor | None = None,
) -> tuple[torch.Tensor, float]:
    """Smooth a 2-D field with missing values.

    Args:
        y: (H, W) data (values at zero-weight pixels are ignored).
        weights: (H, W) non-negative weights, 0 = missing.
        s: smoothing parameter (Garcia's convention); None chooses it by GCV.
        robust: iteratively re-weight with bisquare weights (3 robust steps).
        max_iter: iterations per robust step.
        tol: relative change of ``z`` that stops the iteration.
        z0: initial guess (default: nearest-neighbour fill of the observed pixels).

    Returns:
        ``(z, s)``: the smooth field (H, W) and the smoothing parameter used.
    """
    if y.ndim != 2 or weights.shape != y.shape:
        raise ValueError(f"y and weights must be (H, W) of one shape, got {tuple(y.shape)}, {tuple(weights.shape)}")
    if (weights < 0).any():
        raise ValueError("weights must be non-negative")
    w = weights.to(y.dtype) * torch.isfinite(y)
    y = torch.where(w > 0, y, torch.zeros_like(y))
    if not (w > 0).any():
        raise ValueError("smoothn needs at least one observed value")
    H, W = y.shape
    fwd, inv, lam2 = _transforms(_lambda(H, W, y.dtype, y.device).square())
    gam, gam_s = lam2, None
    weighted = bool((w != 1).any())
    if z0 is None:
        z0 = (
            nearest_fill(torch.where(w > 0, y.clamp_min(1e-30), torch.zeros_like(y))[None, None])[0, 0]
            if weighted
            else torch.zeros_like(y)
        )
        z0 = torch.where(w > 0, y, z0)
    rf = 1.75 if weighted else 1.0  # relaxation factor (Garcia) speeds up convergence
    if s is not None and weighted and fwd is dct2 and _use_matrix(y, H) and _use_matrix(y, W):
        return _smoothn_spectral(y, w, z0, 1 / (1 + s * lam2), rf, robust, max_iter, tol, s), float(s)
    z = z0.clone()
    n_obs = float((w > 0).sum())
    auto = s is None
    n = y.numel()
    log_s = torch.linspace(-3, 6, 28, dtype=torch.float64).tolist()
    wtot = w.clone()
    steps = 3 if robust else 1
    for _ in range(steps):
        it = 0
        change = math.inf
        while change > tol and it < max_iter:
            it += 1
            dct_y = fwd(wtot * (y - z) + z)
            if auto and (it & (it - 1)) == 0:  # GCV at iterations 1, 2, 4, 8, ...
                best = None
                for ls in log_s:
                    gam = 1 / (1 + 10**ls * lam2)
                    yhat = inv(gam * dct_y)
                    rss = float((wtot * (y - yhat) ** 2).sum())
                    trh = float(gam.sum())
                    score = rss / n_obs / (1 - trh / n) ** 2
                    if best is None or score < best[0]:
                        best = (score, 10**ls)
                s = best[1]
            if gam_s != s:  # Gamma changes only with s
                gam, gam_s = 1 / (1 + s * lam2), s
            z_new = rf * inv(gam * dct_y) + (1 - rf) * z
            change = float(torch.linalg.vector_norm(z - z_new) / torch.linalg.vector_norm(z_new).clamp_min(1e-30))
            z = z_new
            if not weighted:
                break
        if robust:
            wtot = robust_weights(y, z, w, s)
    return z, float(s)


def _smoothn_spectral(
    y: torch.Tensor,
    w: torch.Tensor,
    z0: torch.Tensor,
    gam: torch.Tensor,
    rf: float,
    robust: bool,
    max_iter: int,
    tol: float,
    s: float,
) -> torch.Tensor:
    """:func:`smoothn`'s fixed-s iteration kept in the DCT domain, reading the field only on the
    rows that hold data. With ``Z = DCT(z)`` the step ``z <- rf IDCT(Gamma DCT(W (y - z) + z)) + (1 -
    rf) z`` is ``Z <- rf Gamma (DCT(W (y - z)) + Z) + (1 - rf) Z``; ``W (y - z)`` is zero off the rows
    ``R`` with observed pixels, so its transform needs only those rows of the input, and the next
    residual only those rows of ``z``: two products of ``|R| / H`` the full size each per iteration
    (a 1/4-resolution KITTI fill has data on 59-65 of 93-94 rows). The change ``|z - z'| / |z'|`` is
    measured on the coefficients (the transform is orthonormal: the same norms). Equal to the
    spatial iteration up to rounding (tests/densify/test_baselines.py)."""
    H, W = y.shape
    ch = dct_matrix(H, y.dtype, y.device)
    cw = dct_matrix(W, y.dtype, y.device)
    rows = torch.nonzero((w > 0).any(1)).squeeze(1)
    ch_r = ch[:, rows].contiguous()  # (H, R): DCT of a map that is zero off the rows R
    ch_rt = ch_r.T.contiguous()  # (R, H): the rows R of an inverse DCT
    cwt = cw.T.contiguous()
    yr, wr = y[rows], w[rows]
    Z = ch @ z0 @ cwt
    zr = z0[rows]
    wt = wr
    gam_rf = rf * gam
    steps = 3 if robust else 1
    for step in range(steps):
        it, change = 0, math.inf
        while change > tol and it < max_iter:
            it += 1
            Z_new = torch.addcmul(Z * (1 - rf), gam_rf, ch_r @ ((wt * (yr - zr)) @ cwt) + Z)
            change = float(torch.linalg.vector_norm(Z - Z_new) / torch.linalg.vector_norm(Z_new).clamp_min(1e-30))
            Z = Z_new
            zr = ch_rt @ Z @ cw
        if robust and step < steps - 1:
            wt = robust_weights(yr, zr, wr, s)
    return ch.T @ Z @ cw


def block_mean(sparse: torch.Tensor, factor: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean of the observed (> 0) pixels of every ``factor x factor`` block of an (H, W) map, and
    the fraction of the block observed (the weight of that mean); the map is zero-padded to whole
    blocks."""
    H, W = sparse.shape
    m = (sparse > 0).to(sparse.dtype)
    pad = (0, (-W) % factor, 0, (-H) % factor)
    num = F.avg_pool2d(F.pad(sparse * m, pad)[None, None], factor)[0, 0]
    den = F.avg_pool2d(F.pad(m, pad)[None, None], factor)[0, 0]
    return torch.where(den > 0, num / den.clamp_min(1e-12), torch.zeros_like(num)), den


class DCTDensifier(nn.Module):
    """Baseline: robust DCT smoothing of the sparse depth map (no variance). Where the smooth field
    undershoots to a depth <= 0 (beyond a near-far edge) the nearest return's depth is returned
    (:func:`~fusionnet.densify.nearest.positive_or_nearest`).

    Args:
        s: fixed smoothing parameter (Garcia's convention, at full resolution); None = GCV (poor at
            LiDAR sparsity).
        robust: bisquare re-weighting.
        max_iter, tol: iteration control.
        factor: smooth at ``1 / factor`` resolution (block means of the returns, weighted by the
            fraction of the block observed, with ``s / factor^4``: the same penalty on the curvature
            per pixel, since a second difference grows as ``factor^2`` and the sums shrink as
            ``factor^2``), then bilinear upsampling. ``factor = 4`` is ~10x faster on KITTI frames;
            the result is the smooth field, so little is lost (README "Densification").
    """

    def __init__(
        self, s: float | None = 1.0, robust: bool = True, max_iter: int = 100, tol: float = 1e-3, factor: int = 1
    ):
        super().__init__()
        factor = check_number("factor", factor, low=1, high=64, integer=True)
        s = check_number("s", s, low=0, above=True, optional=True)  # None: chosen by GCV
        max_iter = check_number("max_iter", max_iter, low=1, high=100_000, integer=True)
        tol = check_number("tol", tol, low=0, above=True)
        self.s, self.robust, self.max_iter, self.tol = s, robust, max_iter, tol
        self.factor = int(factor)

    def _smooth(self, d: torch.Tensor) -> torch.Tensor:
        f = self.factor
        if f == 1:
            return smoothn(d, (d > 0).to(d.dtype), self.s, self.robust, self.max_iter, self.tol)[0]
        y, w = block_mean(d, f)
        s = None if self.s is None else self.s / f**4
        z, _ = smoothn(y, w, s, self.robust, self.max_iter, self.tol)
        up = F.interpolate(z[None, None], scale_factor=f, mode="bilinear", align_corners=False)[0, 0]
        return up[: d.shape[0], : d.shape[1]]

    @half_in_float32
    def forward(self, grey: torch.Tensor, sparse_depth: torch.Tensor):
        check_inputs(grey, sparse_depth)
        sparse_depth = clean_sparse(sparse_depth)
        out = torch.zeros_like(sparse_depth)
        for b in range(sparse_depth.shape[0]):  # frames, not pixels
            d = sparse_depth[b, 0]
            if not (d > 0).any():
                continue
            out[b, 0] = self._smooth(d)
        return positive_or_nearest(out, sparse_depth), None
