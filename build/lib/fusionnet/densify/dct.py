"""Orthonormal DCT-II / DCT-III along one or two dimensions, via the FFT (CPU and CUDA, any float dtype)."""

from __future__ import annotations

import math

import torch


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
    return dct(dct(x, -1), -2)


def idct2(x: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`dct2`."""
    return idct(idct(x, -2), -1)
