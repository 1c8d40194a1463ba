"""Orthonormal DCT-II / DCT-III along one or two dimensions (CPU and CUDA, any float dtype).

Short axes (``n <= MATRIX_MAX``) multiply by the cached DCT matrix: one GEMM instead of a complex
FFT with its reorderings, 6x faster on an 88 x 304 map (the 1/4-resolution KITTI fill) and no slower
up to 1216; longer axes use the FFT (``O(n log n)``). Both equal ``scipy.fft.dct(norm="ortho")``.

:func:`dct2_blocked` / :func:`idct2_blocked` halve the multiplications of a large 2-D transform by the
DCT matrix's symmetry (even rows are symmetric, odd rows antisymmetric about the middle column: fold
the input into sums and differences of mirrored samples, then two half-size products per axis), and
keep the coefficients in :func:`block_order` (even frequencies first) so no interleaving pass is
needed; a diagonal filter permuted alike (:func:`smoothn`'s ``Gamma``) applies unchanged."""

from __future__ import annotations

import functools
import math

import torch

MATRIX_MAX = 1280


@functools.lru_cache(maxsize=32)
def dct_matrix(n: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """The orthonormal DCT-II matrix ``C`` (n, n): ``dct(x) = x @ C.T``, ``idct(X) = X @ C``
    (built in float64, cached per size, dtype and device)."""
    k = torch.arange(n, dtype=torch.float64)[:, None]
    i = torch.arange(n, dtype=torch.float64)[None]
    c = torch.cos(math.pi * (2 * i + 1) * k / (2 * n)) * math.sqrt(2.0 / n)
    c[0] /= math.sqrt(2.0)
    return c.to(dtype=dtype, device=device)


def _use_matrix(x: torch.Tensor, n: int) -> bool:
    return n <= MATRIX_MAX and x.dtype in (torch.float16, torch.bfloat16, torch.float32, torch.float64)


def _scale(n: int, dtype, device) -> torch.Tensor:
    s = torch.full((n,), math.sqrt(1.0 / (2 * n)), dtype=dtype, device=device)
    s[0] = math.sqrt(1.0 / (4 * n))
    return s


def dct(x: torch.Tensor, dim: int = -1) -> torch.Tensor:
    """Orthonormal DCT-II along ``dim`` (equals ``scipy.fft.dct(x, type=2, norm='ortho')``).

    Example:
        >>> torch.allclose(idct(dct(torch.arange(5.0))), torch.arange(5.0), atol=1e-5)
        True
    """
    x = x.movedim(dim, -1)
    n = x.shape[-1]
    if _use_matrix(x, n):
        return (x @ dct_matrix(n, x.dtype, x.device).T).movedim(-1, dim)
    v = torch.cat((x[..., ::2], x[..., 1::2].flip(-1)), -1)
    V = torch.fft.fft(v, dim=-1)
    k = torch.arange(n, dtype=x.dtype, device=x.device)
    w = torch.exp(torch.complex(torch.zeros_like(k), -math.pi * k / (2 * n)))
    out = 2 * (V * w).real * _scale(n, x.dtype, x.device)
    return out.movedim(-1, dim)


def idct(X: torch.Tensor, dim: int = -1) -> torch.Tensor:
    """Inverse of :func:`dct` (orthonormal DCT-III)."""
    X = X.movedim(dim, -1)
    n = X.shape[-1]
    if _use_matrix(X, n):
        return (X @ dct_matrix(n, X.dtype, X.device)).movedim(-1, dim)
    Y = X / _scale(n, X.dtype, X.device)  # unnormalised DCT-II coefficients
    k = torch.arange(n, dtype=X.dtype, device=X.device)
    Yrev = torch.cat((torch.zeros_like(Y[..., :1]), Y[..., 1:].flip(-1)), -1)  # Y_{N-k}, Y_N = 0
    w = torch.exp(torch.complex(torch.zeros_like(k), math.pi * k / (2 * n)))
    V = torch.complex(Y, -Yrev) * w / 2
    v = torch.fft.ifft(V, dim=-1).real
    x = torch.empty_like(v)
    half = (n + 1) // 2
    x[..., ::2] = v[..., :half]
    x[..., 1::2] = v[..., half:].flip(-1)
    return x.movedim(-1, dim)


BLOCKED_MIN = 1 << 16
"""Pixels from which :func:`~fusionnet.densify.dct_smoothing.smoothn` uses the blocked transforms
(1.5-1.7x faster on a 352 x 1216 map; on an 88 x 304 map the extra passes cost what the halved
products save)."""


@functools.lru_cache(maxsize=32)
def folded_matrices(n: int, dtype: torch.dtype, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    """The even-frequency rows of the DCT matrix on the first ``ceil(n / 2)`` columns and the odd ones
    on the first ``floor(n / 2)``: ``C[0::2, :ceil(n/2)]``, ``C[1::2, :n//2]``."""
    c = dct_matrix(n, torch.float64, torch.device("cpu"))
    h2, h = (n + 1) // 2, n // 2
    return (
        c[0::2, :h2].contiguous().to(dtype=dtype, device=device),
        c[1::2, :h].contiguous().to(dtype=dtype, device=device),
    )


def block_order(n: int, device: torch.device | str = "cpu") -> torch.Tensor:
    """The frequencies in the order of the blocked transforms: even ones, then odd ones."""
    return torch.cat((torch.arange(0, n, 2, device=device), torch.arange(1, n, 2, device=device)))


def _fold(x: torch.Tensor, dim: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Sums (with the middle sample when the length is odd) and differences of mirrored samples."""
    n = x.shape[dim]
    h2, h = (n + 1) // 2, n // 2
    lo, hi = x.narrow(dim, 0, h2), x.narrow(dim, h2, h).flip(dim)
    diff = lo.narrow(dim, 0, h) - hi
    if h2 == h:
        return lo + hi, diff
    return torch.cat((lo.narrow(dim, 0, h) + hi, lo.narrow(dim, h, 1)), dim), diff


def _unfold(even: torch.Tensor, odd: torch.Tensor, dim: int) -> torch.Tensor:
    """Inverse of :func:`_fold` after the half-size products: ``x_i = e_i + o_i``, ``x_{n-1-i} = e_i - o_i``."""
    h = odd.shape[dim]
    eh = even.narrow(dim, 0, h)
    if even.shape[dim] > h:
        return torch.cat((eh + odd, even.narrow(dim, h, 1), (eh - odd).flip(dim)), dim)
    return torch.cat((eh + odd, (eh - odd).flip(dim)), dim)


def dct2_blocked(x: torch.Tensor) -> torch.Tensor:
    """:func:`dct2` with the coefficients permuted by :func:`block_order` along both dimensions
    (``dct2(x)[..., block_order(H)][..., block_order(W)]``), at about half the multiplications.

    Example:
        >>> x = torch.rand(5, 6, dtype=torch.float64)
        >>> torch.allclose(dct2_blocked(x), dct2(x)[block_order(5)][:, block_order(6)])
        True
    """
    H, W = x.shape[-2:]
    eh, oh = folded_matrices(H, x.dtype, x.device)
    ew, ow = folded_matrices(W, x.dtype, x.device)
    a, b = _fold(x, -2)
    rows = torch.cat((eh @ a, oh @ b), -2)
    a, b = _fold(rows, -1)
    return torch.cat((a @ ew.T, b @ ow.T), -1)


def idct2_blocked(x: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`dct2_blocked` (coefficients in :func:`block_order`)."""
    H, W = x.shape[-2:]
    eh, oh = folded_matrices(H, x.dtype, x.device)
    ew, ow = folded_matrices(W, x.dtype, x.device)
    h2, w2 = (H + 1) // 2, (W + 1) // 2
    rows = _unfold(x[..., :w2] @ ew, x[..., w2:] @ ow, -1)
    return _unfold(eh.T @ rows[..., :h2, :], oh.T @ rows[..., h2:, :], -2)


def dct2(x: torch.Tensor) -> torch.Tensor:
    """2-D orthonormal DCT-II over the last two dimensions."""
    h, w = x.shape[-2:]
    if _use_matrix(x, h) and _use_matrix(x, w):
        return dct_matrix(h, x.dtype, x.device) @ x @ dct_matrix(w, x.dtype, x.device).T
    return dct(dct(x, -1), -2)


def idct2(x: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`dct2`."""
    h, w = x.shape[-2:]
    if _use_matrix(x, h) and _use_matrix(x, w):
        return dct_matrix(h, x.dtype, x.device).T @ x @ dct_matrix(w, x.dtype, x.device)
    return idct(idct(x, -2), -1)
