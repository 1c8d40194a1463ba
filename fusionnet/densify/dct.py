"""Orthonormal DCT-II / DCT-III along one or two dimensions (CPU and CUDA, any float dtype).

Short axes (``n <= MATRIX_MAX``) multiply by the cached DCT matrix: one GEMM instead of a complex
FFT with its reorderings, 6x faster on an 88 x 304 map (the 1/4-resolution KITTI fill) and no slower
up to 1216; longer axes use the FFT (``O(n log n)``). Both equal ``scipy.fft.dct(norm="ortho")``."""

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
