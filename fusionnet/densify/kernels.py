"""Covariance functions for the GP densifier (SPEC §3).

Each kernel stores raw parameters behind softplus (positive by construction), exposes
``lengthscale`` and ``outputscale`` (the signal variance ``sigma_f^2``, its own factor), and
says which pixel features it uses. Features of a pixel are ``(row, col, grey)``; ``row`` and
``col`` in pixels, ``grey`` in [0, 1].

* :class:`SpatialGreyKernel` -- the paper's kernel: ``sigma_f^2 exp(-|x-x'|^2 / 2K_p) exp(-(I-I')^2 / 2K_I)``,
  i.e. an ARD RBF over (row, col, grey) with length scales ``(sqrt K_p, sqrt K_p, sqrt K_I)``.
* :class:`SpatialKernel` -- spatial closeness only (the grey factor switched off).
* :class:`Matern52Kernel` -- Matern-5/2 over the same ARD distance.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from fusionnet.checks import check_number


def inv_softplus(x: float) -> float:
    """Inverse of softplus, for initialising raw parameters."""
    return x + math.log(-math.expm1(-x)) if x < 20 else x


def log_sqrt_tiny(dtype: torch.dtype) -> float:
    """``log(sqrt(smallest normal number))`` of a float dtype: below it kernel values are zeroed."""
    return 0.5 * math.log(torch.finfo(dtype).tiny)


def scaled_sqdist(x1: torch.Tensor, x2: torch.Tensor, lengthscale: torch.Tensor) -> torch.Tensor:
    """Squared ARD distance ``sum_d ((x1_d - x2_d) / l_d)^2``.

    Args:
        x1: (P, N, D). x2: (P, M, D). lengthscale: (D,).

    Returns:
        (P, N, M), computed by broadcasting differences (exact; no ``a^2 + b^2 - 2ab`` cancellation).
    """
    if x1.shape[-1] != x2.shape[-1] or lengthscale.shape[-1] != x1.shape[-1]:
        raise ValueError(
            f"feature dimensions differ: x1 {tuple(x1.shape)}, x2 {tuple(x2.shape)}, "
            f"lengthscale {tuple(lengthscale.shape)}"
        )
    ls = lengthscale.to(x1)
    a = x1 / ls
    b = x2 / ls
    if not (torch.is_grad_enabled() and (a.requires_grad or b.requires_grad)):
        # exact differences (no matmul expansion), one fused op; its gradient at zero distance is
        # not usable, hence the loop below when autograd is on
        return torch.cdist(a, b, compute_mode="donot_use_mm_for_euclid_dist").square_()
    d = torch.zeros(a.shape[:-1] + (b.shape[-2],), dtype=a.dtype, device=a.device)
    for k in range(a.shape[-1]):  # D is 2 or 3: a loop over features, not points
        diff = a[..., :, None, k] - b[..., None, :, k]
        d = d + diff * diff
    return d


def rbf_ard(x1: torch.Tensor, x2: torch.Tensor, lengthscale: torch.Tensor, signal_var) -> torch.Tensor:
    """ARD squared-exponential kernel ``signal_var * exp(-0.5 * sqdist)``, shape (P, N, M).

    Example:
        >>> x = torch.zeros(1, 2, 3)
        >>> rbf_ard(x, x, torch.ones(3), 2.0)[0].tolist()
        [[2.0, 2.0], [2.0, 2.0]]
    """
    d = scaled_sqdist(x1, x2, lengthscale)
    sv = torch.as_tensor(signal_var, dtype=d.dtype, device=d.device)
    if not (torch.is_grad_enabled() and (d.requires_grad or sv.requires_grad)):  # in place: 3 passes fewer
        return exp_no_subnormal_(d.mul_(-0.5)).mul_(sv)
    arg = -0.5 * d
    # exact zeros instead of values whose products go subnormal (slow on CPUs, numerically irrelevant)
    return sv * torch.exp(F.threshold(arg, log_sqrt_tiny(arg.dtype), -math.inf))


def matern52_ard(x1: torch.Tensor, x2: torch.Tensor, lengthscale: torch.Tensor, signal_var) -> torch.Tensor:
    """ARD Matern-5/2 kernel, shape (P, N, M)."""
    r = torch.sqrt(scaled_sqdist(x1, x2, lengthscale).clamp_min(1e-30)) * math.sqrt(5.0)
    return signal_var * (1 + r + r * r / 3) * torch.exp(-r)


class Kernel(nn.Module):
    """Base: positive ``lengthscale`` (D,) and ``outputscale`` via softplus; the covariance is the ARD
    squared exponential. A new kernel overrides :meth:`covariance` (and, when its covariance on the
    patch grid has a faster form than the generic one, :meth:`cross_on_grid`).

    Args:
        lengthscale: initial raw length scales (subclasses map them to one per used feature).
        outputscale: initial signal variance ``sigma_f^2`` (m^2).
        features: indices into ``(row, col, grey)`` that the kernel reads.
    """

    def __init__(self, lengthscale, outputscale: float, features: tuple[int, ...]):
        super().__init__()
        ls = torch.as_tensor(lengthscale, dtype=torch.float64).flatten()
        if not torch.isfinite(ls).all() or (ls <= 0).any():
            raise ValueError(f"length scales must be finite and positive, got {ls.tolist()}")
        check_number("outputscale", outputscale, low=0, above=True)
        self.features = tuple(features)
        self.raw_lengthscale = nn.Parameter(torch.tensor([inv_softplus(float(v)) for v in ls]))
        self.raw_outputscale = nn.Parameter(torch.tensor(inv_softplus(float(outputscale))))

    @property
    def lengthscale(self) -> torch.Tensor:
        return F.softplus(self.raw_lengthscale)

    @property
    def outputscale(self) -> torch.Tensor:
        return F.softplus(self.raw_outputscale)

    def select(self, x: torch.Tensor) -> torch.Tensor:
        """Pick this kernel's features from (..., 3) ``(row, col, grey)``."""
        if x.shape[-1] == len(self.features):
            return x
        return x[..., list(self.features)]

    def covariance(self, x1: torch.Tensor, x2: torch.Tensor) -> torch.Tensor:
        """Covariance (P, N, M) of this kernel's features (P, N, D) and (P, M, D): ARD RBF."""
        return rbf_ard(x1, x2, self.lengthscale, self.outputscale)

    def forward(self, x1: torch.Tensor, x2: torch.Tensor) -> torch.Tensor:
        """Covariance (P, N, M) between feature sets (P, N, 3) and (P, M, 3)."""
        return self.covariance(self.select(x1), self.select(x2))

    def cross_on_grid(self, x: torch.Tensor, query_grey: torch.Tensor, n: int, real: torch.Tensor) -> torch.Tensor:
        """``K(X, X*)`` (P, N, n*n) between training features (P, N, 3) and the patch's n x n pixel grid
        with grey levels ``query_grey`` (P, n*n), padding rows (``real`` False) zeroed. With the RBF
        covariance its exponent is separable on the grid (:func:`grid_cross_covariance`); a kernel
        that overrides :meth:`covariance` gets the generic form (:func:`generic_grid_cross`)."""
        if type(self).covariance is Kernel.covariance:
            return grid_cross_covariance(self, x, query_grey, n, real)
        return generic_grid_cross(self, x, query_grey, n, real)

    def extra_repr(self) -> str:
        return f"lengthscale={self.lengthscale.tolist()}, outputscale={self.outputscale.item():.4g}"


class SpatialGreyKernel(Kernel):
    """The paper's kernel (eqs. 11-12 with a signal variance): ARD RBF over (row, col, grey).

    Args:
        k_p: spatial width ``K_p`` (pixels^2); length scale ``sqrt(K_p)``.
        k_i: grey-level width ``K_I``; length scale ``sqrt(K_I)``.
        outputscale: ``sigma_f^2``.
        k_p_rows: optional separate spatial width along the rows (an anisotropic extension).
    """

    def __init__(self, k_p: float = 36.0, k_i: float = 0.01, outputscale: float = 1.0, k_p_rows: float | None = None):
        # isotropic (the paper): one spatial length scale; k_p_rows given: rows get their own
        # (LiDAR rings are far apart vertically and dense horizontally)
        check_number("k_p", k_p, low=0, above=True)
        check_number("k_i", k_i, low=0, above=True)
        check_number("k_p_rows", k_p_rows, low=0, above=True, optional=True)
        self.ard = k_p_rows is not None
        init = [math.sqrt(k_p_rows), math.sqrt(k_p), math.sqrt(k_i)] if self.ard else [math.sqrt(k_p), math.sqrt(k_i)]
        super().__init__(init, outputscale, (0, 1, 2))

    @property
    def lengthscale(self) -> torch.Tensor:
        ls = F.softplus(self.raw_lengthscale)
        if self.ard:
            return ls
        return torch.stack((ls[0], ls[0], ls[1]))

    @property
    def k_p(self) -> torch.Tensor:
        """Spatial width ``K_p`` (along the columns when the rows have their own)."""
        return self.lengthscale[1] ** 2

    @property
    def k_i(self) -> torch.Tensor:
        return self.lengthscale[2] ** 2


class SpatialKernel(Kernel):
    """Spatial closeness only (eq. 11): isotropic RBF over (row, col)."""

    def __init__(self, k_p: float = 36.0, outputscale: float = 1.0):
        check_number("k_p", k_p, low=0, above=True)
        super().__init__([math.sqrt(k_p)], outputscale, (0, 1))

    @property
    def lengthscale(self) -> torch.Tensor:
        return F.softplus(self.raw_lengthscale).expand(2)

    def select(self, x):
        return x[..., :2]


class Matern52Kernel(SpatialGreyKernel):
    """Matern-5/2 over the paper's (row, col, grey) distance."""

    def covariance(self, x1: torch.Tensor, x2: torch.Tensor) -> torch.Tensor:
        return matern52_ard(x1, x2, self.lengthscale, self.outputscale)


def exp_no_subnormal_(arg: torch.Tensor) -> torch.Tensor:
    """In-place ``exp`` that returns exact zeros below ``sqrt(tiny)`` (1e-19 in float32, 1e-154 in float64).

    Kernel values of far-apart pixels are tiny; their products in the solve (``V * V``, ``L^-1 K``)
    become subnormal numbers, whose arithmetic is several times slower on CPUs. Zeroing the kernel
    below ``sqrt(tiny)`` keeps every product normal and changes results by < 1e-15 relative.
    """
    return F.threshold_(arg, log_sqrt_tiny(arg.dtype), -math.inf).exp_()  # type: ignore[attr-defined]


def generic_grid_cross(
    kernel: Kernel, x: torch.Tensor, query_grey: torch.Tensor, n: int, real: torch.Tensor
) -> torch.Tensor:
    """``K(X, X*)`` (P, N, n*n) for any kernel: the grid's ``(row, col, grey)`` features built, then the
    kernel evaluated on them; padding rows zeroed."""
    q = torch.arange(n, dtype=x.dtype, device=x.device)
    xq = torch.stack((q[:, None].expand(n, n).reshape(-1), q[None, :].expand(n, n).reshape(-1)), -1)
    xq = torch.cat((xq.expand(x.shape[0], -1, -1), query_grey[..., None]), -1)
    return kernel(x, xq) * real[..., None].to(x.dtype)


def grid_cross_covariance(
    kernel: Kernel, x_train: torch.Tensor, query_grey: torch.Tensor, n: int, real: torch.Tensor | None = None
) -> torch.Tensor:
    """``K(X, X*)`` (P, N, n*n) for an RBF kernel when X* is the patch's n x n pixel grid.

    The spatial exponent is separable on the grid: ``-dr^2/2l_r^2 - dc^2/2l_c^2`` is an outer sum of
    (P, N, n) row and column terms, so the full (P, N, n*n) tensor is built with one add, the grey
    term and one exp. The signal variance and the padding mask ``real`` (P, N) are folded into the
    small row term.
    """
    ls = kernel.lengthscale.to(x_train)
    q = torch.arange(n, dtype=x_train.dtype, device=x_train.device)
    log_sv = torch.log(kernel.outputscale.to(x_train))
    ar = -0.5 * ((x_train[..., 0:1] - q) / ls[0]) ** 2 + log_sv  # (P, N, n)
    if real is not None:
        ar = ar.masked_fill(~real[..., None], -math.inf)
    ac = -0.5 * ((x_train[..., 1:2] - q) / ls[1]) ** 2
    P, N, _ = x_train.shape
    lo = log_sqrt_tiny(x_train.dtype)
    grad = torch.is_grad_enabled() and (x_train.requires_grad or ls.requires_grad or log_sv.requires_grad)
    if 2 not in kernel.features:
        arg = (ar[..., :, None] + ac[..., None, :]).reshape(P, N, n * n)
    elif grad:
        d = (x_train[..., 2:3] - query_grey[:, None, :]) / ls[2]
        arg = (ar[..., :, None] + ac[..., None, :]).reshape(P, N, n * n) - 0.5 * d * d
    else:  # fused in-place passes: arg = ar (+) ac - d^2, built in the (P, N, n, n) layout
        c = 0.7071067811865476 / ls[2]
        d = (x_train[..., 2:3] * c - query_grey[:, None, :] * c).view(P, N, n, n)
        arg = torch.addcmul(ar[..., :, None], d, d, value=-1.0).add_(ac[..., None, :]).view(P, N, n * n)
    if grad:
        return torch.exp(F.threshold(arg, lo, -math.inf))
    return exp_no_subnormal_(arg)
