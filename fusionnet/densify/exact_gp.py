"""Batched exact GP regression over padded, ragged patches (SPEC §3, corrected eqs. 9-10).

For each patch ``p`` with ``N_p = lengths[p]`` training points::

    K_y  = K(X, X) + sigma_n^2 I
    mu*  = m + K(X, X*)^T K_y^-1 (f - m)
    var* = diag K(X*, X*) - diag K(X, X*)^T K_y^-1 K(X, X*)

Padding (rows ``i >= N_p``) is inert: identity rows/columns in ``K_y``, zero targets, zero
cross-covariance, so a padded patch gives exactly the unpadded result.

Numerics: the Cholesky factorisation of every system is attempted in the input dtype; systems
that fail get jitter (``1e-6, 1e-4, 1e-2`` times the signal variance) added *to themselves
only*; systems that still fail are solved in float64. Counts are returned in :class:`SolveStats`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch

from fusionnet.densify.kernels import rbf_ard

JITTERS = (1e-6, 1e-4, 1e-2)


@dataclass
class SolveStats:
    """How many systems needed each rescue (all counts are patches)."""

    systems: int = 0
    jitter: int = 0
    float64: int = 0
    failed: int = 0

    def __iadd__(self, other: SolveStats) -> SolveStats:
        self.systems += other.systems
        self.jitter += other.jitter
        self.float64 += other.float64
        self.failed += other.failed
        return self


def _check_batch(x_train, y_train, x_query, lengths):
    if x_train.ndim != 3 or x_query.ndim != 3:
        raise ValueError(
            f"x_train and x_query must be (P, N, D) and (P, M, D), got {tuple(x_train.shape)}, {tuple(x_query.shape)}"
        )
    P, N, D = x_train.shape
    if x_query.shape[0] != P or x_query.shape[2] != D:
        raise ValueError(f"x_query {tuple(x_query.shape)} does not match x_train {tuple(x_train.shape)}")
    if y_train.shape != (P, N):
        raise ValueError(f"y_train must have shape ({P}, {N}), got {tuple(y_train.shape)}")
    if lengths.shape != (P,):
        raise ValueError(f"lengths must have shape ({P},), got {tuple(lengths.shape)}")
    if lengths.numel() and (int(lengths.min()) < 0 or int(lengths.max()) > N):
        raise ValueError(f"lengths must lie in [0, {N}]")


def padding_mask(lengths: torch.Tensor, n: int) -> torch.Tensor:
    """(P, N) bool, True for real (non-padding) entries."""
    return torch.arange(n, device=lengths.device)[None, :] < lengths[:, None]


TRIL_BASE = 32


def tril_inverse(L: torch.Tensor, base: int = TRIL_BASE) -> torch.Tensor:
    """Inverse of lower-triangular matrices ``L`` (..., N, N) by recursive 2 x 2 blocking:
    ``[[A, 0], [B, C]]^-1 = [[A^-1, 0], [-C^-1 B A^-1, C^-1]]``, the two off-diagonal products
    batched matrix multiplications, blocks of at most ``base`` rows by a triangular solve. The same
    result as ``solve_triangular(L, I)`` to rounding; for 128 systems of N = 64 / 128 / 200 (CPU,
    one thread) 5.1 / 19.4 / 14.8 ms instead of 10.1 / 45.4 / 37.7 ms, where a batched triangular
    solve against the identity spends its time on the zeros (the whole GP on a 64-beam KITTI frame:
    261 instead of 297 ms, alternated runs; windows of <= 32 returns are unchanged)."""
    N = L.shape[-1]
    if N <= base:
        eye = torch.eye(N, dtype=L.dtype, device=L.device).expand(L.shape)
        return torch.linalg.solve_triangular(L, eye, upper=False)
    h = N // 2
    A = tril_inverse(L[..., :h, :h], base)
    C = tril_inverse(L[..., h:, h:], base)
    out = torch.zeros_like(L)
    out[..., :h, :h] = A
    out[..., h:, h:] = C
    out[..., h:, :h] = -(C @ (L[..., h:, :h] @ A))
    return out


def robust_cholesky(K: torch.Tensor, scale: torch.Tensor | float) -> tuple[torch.Tensor, SolveStats]:
    """Cholesky of a batch of SPD matrices (P, N, N) with per-system rescue.

    Returns the lower factor in K's dtype when possible; systems that fail even with jitter are
    factorised in float64 and cast back (their factor is still accurate to the dtype's precision
    for the solves that follow, since the jittered float64 system is well defined). Systems that
    fail everywhere get the factor of ``diag(K)`` (independent points) and are counted as failed.
    """
    stats = SolveStats(systems=K.shape[0])
    L, info = torch.linalg.cholesky_ex(K)
    bad = info != 0
    if not bad.any():
        return L, stats
    L = L.clone()
    eye = torch.eye(K.shape[-1], dtype=K.dtype, device=K.device)
    idx = torch.nonzero(bad).squeeze(1)
    scale_t = torch.as_tensor(scale, dtype=K.dtype, device=K.device)
    for j in JITTERS:
        Kj = K[idx] + (j * scale_t) * eye
        Lj, infoj = torch.linalg.cholesky_ex(Kj)
        okj = infoj == 0
        if okj.any():
            L[idx[okj]] = Lj[okj]
            stats.jitter += int(okj.sum())
        idx = idx[~okj]
        if idx.numel() == 0:
            return L, stats
    K64 = K[idx].double() + (JITTERS[0] * float(scale_t)) * torch.eye(K.shape[-1], dtype=torch.float64, device=K.device)
    L64, info64 = torch.linalg.cholesky_ex(K64)
    ok64 = info64 == 0
    if ok64.any():
        L[idx[ok64]] = L64[ok64].to(K.dtype)
        stats.float64 += int(ok64.sum())
    left = idx[~ok64]
    if left.numel():
        d = torch.diagonal(K[left], dim1=-2, dim2=-1).clamp_min(float(scale_t) * 1e-2)
        L[left] = torch.diag_embed(d.sqrt())
        stats.failed += int(left.numel())
    return L, stats


def gp_posterior(
    x_train: torch.Tensor,
    y_train: torch.Tensor,
    x_query: torch.Tensor,
    lengths: torch.Tensor,
    lengthscale: torch.Tensor,
    signal_var: float | torch.Tensor,
    noise_var: float | torch.Tensor,
    mean: torch.Tensor | None = None,
    kernel: Callable | None = None,
    return_stats: bool = False,
):
    """Posterior mean and variance of an exact GP, batched over padded patches.

    Args:
        x_train: (P, N, D) training inputs, padded.
        y_train: (P, N) targets (padding values are ignored).
        x_query: (P, M, D) query inputs.
        lengths: (P,) number of real training points per patch (0 allowed: prior).
        lengthscale: (D,) ARD length scales.
        signal_var: ``sigma_f^2``.
        noise_var: ``sigma_n^2``.
        mean: (P,) constant prior mean per patch (default 0).
        kernel: optional ``kernel(x1, x2) -> (P, N, M)`` replacing the RBF (then
            ``lengthscale``/``signal_var`` are only used for scaling the jitter).
        return_stats: also return :class:`SolveStats`.

    Returns:
        ``(mean (P, M), var (P, M))`` of the latent function (add ``noise_var`` for a noisy
        observation), in the input dtype.

    Example:
        >>> x = torch.tensor([[[0.0], [1.0]]]); q = torch.tensor([[[0.0]]])
        >>> m, v = gp_posterior(x, torch.tensor([[1.0, 1.0]]), q, torch.tensor([2]), torch.ones(1), 1.0, 1e-6)
        >>> round(m.item(), 4), v.item() < 1e-5
        (1.0, True)
    """
    _check_batch(x_train, y_train, x_query, lengths)
    P, N, _ = x_train.shape
    M = x_query.shape[1]
    dt, dev = x_train.dtype, x_train.device
    lengths = lengths.to(dev)
    if mean is None:
        mean = torch.zeros(P, dtype=dt, device=dev)
    sv = torch.as_tensor(signal_var, dtype=dt, device=dev)
    nv = torch.as_tensor(noise_var, dtype=dt, device=dev)
    kfun = kernel if kernel is not None else (lambda a, b: rbf_ard(a, b, lengthscale, sv))
    real = padding_mask(lengths, N)
    Kxx = kfun(x_train, x_train)
    Kxq = kfun(x_train, x_query)
    if kernel is None:
        prior_var = sv.expand(P, M)
    else:
        prior_var = torch.diagonal(kfun(x_query, x_query), dim1=-2, dim2=-1)
    resid = y_train - mean[:, None]
    dmu, var, stats = solve_posterior(Kxx, Kxq, resid, real, nv, prior_var, sv.detach())
    mu = mean[:, None] + dmu
    if return_stats:
        return mu, var, stats
    return mu, var


def noisy_gram(K: torch.Tensor, real: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
    """``K_y`` of padded systems: ``K`` (P, N, N) with padding rows and columns zeroed and the
    per-point ``noise`` (P, N) on the diagonal (1 on padding entries: identity rows). In place on
    ``K`` when autograd does not need it (the caller's ``K`` is then consumed)."""
    dt = K.dtype
    realf = real.to(dt)
    diag = torch.where(real, noise, torch.ones((), dtype=dt, device=K.device))
    if torch.is_grad_enabled() and (K.requires_grad or diag.requires_grad):
        return K * (realf[:, :, None] * realf[:, None, :]) + torch.diag_embed(diag)
    K = K.mul_(realf[:, :, None]).mul_(realf[:, None, :])
    K.diagonal(dim1=-2, dim2=-1).add_(diag)
    return K


def solve_posterior(
    Kxx: torch.Tensor,
    Kxq: torch.Tensor,
    resid: torch.Tensor,
    real: torch.Tensor,
    noise_var: torch.Tensor,
    prior_var: torch.Tensor,
    scale: torch.Tensor | float,
    cross_masked: bool = False,
) -> tuple[torch.Tensor, torch.Tensor, SolveStats]:
    """The shared solve: given noise-free ``K(X, X)`` (P, N, N), ``K(X, X*)`` (P, N, M), residual
    targets (P, N) and the padding mask (P, N), return the posterior mean offset ``K*^T K_y^-1 r``,
    the variance ``prior_var - diag(K*^T K_y^-1 K*)`` (P, M) and the rescue counts.
    ``cross_masked``: the caller already zeroed the padding rows of ``Kxq`` (saves a pass).
    ``prior_var`` may be a scalar tensor (stationary kernel). ``Kxx`` is consumed (see
    :func:`noisy_gram`). :func:`factor_systems` + :func:`posterior_from_factors` are the same in two
    steps, so that the cross-covariance can be built and used in cache-sized pieces."""
    if not cross_masked:
        Kxq = Kxq * real.to(Kxq.dtype)[:, :, None]
    alpha, Linv, stats = factor_systems(Kxx, resid, real, noise_var, scale)
    dmu, var = posterior_from_factors(Kxq, alpha, Linv, prior_var)
    return dmu, var, stats


def factor_systems(
    Kxx: torch.Tensor, resid: torch.Tensor, real: torch.Tensor, noise_var: torch.Tensor, scale: torch.Tensor | float
) -> tuple[torch.Tensor, torch.Tensor, SolveStats]:
    """``(K_y^-1 r (P, N, 1), L^-1 (P, N, N), stats)`` of padded systems (``Kxx`` is consumed)."""
    P, N = resid.shape
    dt, dev = Kxx.dtype, Kxx.device
    Kxx = noisy_gram(Kxx, real, noise_var.to(dt).expand(P, N))
    r = torch.where(real, resid, torch.zeros((), dtype=dt, device=dev))
    L, stats = robust_cholesky(Kxx, scale)
    alpha = torch.cholesky_solve(r.unsqueeze(-1), L)  # (P, N, 1) = K_y^-1 r
    # L^-1 once per system, then one batched matmul per query block (much faster than a batched
    # trsm over M columns)
    return alpha, tril_inverse(L), stats


def posterior_from_factors(
    Kxq: torch.Tensor, alpha: torch.Tensor, Linv: torch.Tensor, prior_var: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean offset (P, M) and variance (P, M) from the padding-masked ``K(X, X*)`` (P, N, M) and the
    factors of :func:`factor_systems` (any subset of their systems, sliced alike)."""
    # both products keep K* (P, N, M) as the right-hand operand, so the long query axis M stays the
    # contiguous one: alpha^T K* is one row per patch, and the column sums of (L^-1 K*)^2 reduce over
    # the short axis N with vector loads along M (the transposed forms, K*^T alpha and row norms of
    # K*^T L^-T, were 2-9x and 1.2-2.5x slower on KITTI-sized windows, one thread)
    dmu = (alpha.transpose(1, 2) @ Kxq).squeeze(1)  # K*^T K_y^-1 r
    V = Linv @ Kxq  # (P, N, M) = L^-1 K*
    if torch.is_grad_enabled() and V.requires_grad:
        explained = (V * V).sum(1)
    else:  # in place: no second (P, N, M) temporary
        explained = V.square_().sum(1)
    return dmu, (prior_var - explained).clamp_min(0)


def student_t_noise(
    Kxx: torch.Tensor,
    resid: torch.Tensor,
    real: torch.Tensor,
    noise_var: torch.Tensor,
    nu: float,
    iters: int,
    scale: torch.Tensor | float,
) -> torch.Tensor:
    """Per-point noise variances (P, N) of a Student-t observation model, by iteratively reweighted
    least squares on leave-one-out residuals.

    A heavy-tailed likelihood is what real LiDAR needs: a return that passes through a gap to the
    background (or a mixed-pixel return) is an outlier to its neighbours, and a Gaussian GP spreads
    it over the whole window. Each iteration computes every point's leave-one-out residual
    ``e_i = [K_y^-1 r]_i / [K_y^-1]_ii`` and its standardised square
    ``z_i^2 = e_i^2 / (s_i + sigma_n^2)`` (``s_i`` the leave-one-out latent variance), and sets the
    point's noise to the Student-t weight's ``sigma_n^2 (nu + z_i^2) / (nu + 1)`` (EM for the
    scale-mixture form of the t). Consistent groups of points keep small residuals (they predict
    each other); isolated disagreeing points get large noise. Padding entries keep ``sigma_n^2``.
    """
    P, N = resid.shape
    dt, dev = Kxx.dtype, Kxx.device
    realf = real.to(dt)
    K0 = Kxx * (realf[:, :, None] * realf[:, None, :])
    base = noise_var.to(dt).expand(P, N)
    noise = base
    r = torch.where(real, resid, torch.zeros((), dtype=dt, device=dev)).unsqueeze(-1)
    for _ in range(int(iters)):
        K = K0.clone()
        K.diagonal(dim1=-2, dim2=-1).add_(torch.where(real, noise, torch.ones((), dtype=dt, device=dev)))
        L, _ = robust_cholesky(K, scale)
        alpha = torch.cholesky_solve(r, L).squeeze(-1)
        # diag(K_y^-1) = column sums of (L^-1)^2; L^-1 is not needed after this (squared in place)
        dinv = tril_inverse(L).square_().sum(-2).clamp_min(torch.finfo(dt).tiny)
        loo_var = (1.0 / dinv - noise).clamp_min(0) + base  # latent LOO variance + sigma_n^2
        z2 = (alpha / dinv).square() / loo_var
        noise = torch.where(real, base * (nu + z2) / (nu + 1), base)
    return noise


def gp_log_marginal_likelihood(
    x_train: torch.Tensor,
    y_train: torch.Tensor,
    lengths: torch.Tensor,
    kernel: Callable,
    noise_var: torch.Tensor,
    mean: torch.Tensor | None = None,
) -> torch.Tensor:
    """Summed log marginal likelihood ``sum_p log N(f_p | m_p, K_y,p)`` over padded patches.

    Padding contributes exactly zero (identity rows, zero residuals). Differentiable in the
    kernel's parameters and ``noise_var``.
    """
    P, N, _ = x_train.shape
    dt, dev = x_train.dtype, x_train.device
    real = padding_mask(lengths.to(dev), N)
    realf = real.to(dt)
    K = kernel(x_train, x_train) * (realf[:, :, None] * realf[:, None, :])
    diag = torch.where(real, noise_var.to(dt).expand(P, N), torch.ones((), dtype=dt, device=dev))
    K = K + torch.diag_embed(diag)
    m = torch.zeros(P, dtype=dt, device=dev) if mean is None else mean
    r = torch.where(real, y_train - m[:, None], torch.zeros((), dtype=dt, device=dev))
    L, _ = robust_cholesky(K, 1.0)
    a = torch.linalg.solve_triangular(L, r.unsqueeze(-1), upper=False).squeeze(-1)
    logdet = 2 * torch.log(torch.diagonal(L, dim1=-2, dim2=-1)).sum(-1)
    return (-0.5 * (a * a).sum(-1) - 0.5 * logdet - 0.5 * lengths.to(dt) * math.log(2 * math.pi)).sum()
