"""Window means by integral images: the cost per pixel does not depend on the window's size, and
each pixel may have its own window (the floor-distance-aware features of
:mod:`fusionnet.fsd.selfsup`)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from fusionnet.threads import map_deterministic

ROW_BLOCK = 64
"""Rows of a per-pixel window mean handed to one CPU thread."""


def integral_image(x: torch.Tensor, pad: int, mode: str = "replicate") -> torch.Tensor:
    """Summed-area table (..., H + 2 pad + 1, W + 2 pad + 1) float64 of ``x`` (..., H, W) padded by
    ``pad`` pixels (``mode`` of :func:`torch.nn.functional.pad`), with a leading zero row and column.
    Float64 sums: no drift over a frame.

    Example:
        >>> integral_image(torch.ones(2, 3), 0)[-1, -1].item()
        6.0
    """
    if x.ndim < 2:
        raise ValueError(f"expected (..., H, W), got {tuple(x.shape)}")
    lead = x.shape[:-2]
    if x.shape[-1] == 0 or x.shape[-2] == 0:
        raise ValueError(f"integral image of an empty image {tuple(x.shape)}")
    p = x.double().reshape(1, -1, *x.shape[-2:])
    if pad:
        p = F.pad(p, (pad, pad, pad, pad), mode=mode)
    s = F.pad(p.cumsum(-1).cumsum(-2), (1, 0, 1, 0))
    return s.reshape(*lead, *s.shape[-2:])


def window_means(s: torch.Tensor, pad: int, radius: torch.Tensor | int) -> torch.Tensor:
    """Mean over each pixel's own ``(2 r + 1)^2`` window, ``r = radius[i, j]`` (H, W) integer
    ``<= pad`` (or one ``int`` for every pixel), from ``s = integral_image(x, pad)`` of ``x``
    (C, H, W); float64 (C, H, W).

    Example:
        >>> x = torch.arange(9.0).reshape(1, 3, 3)
        >>> window_means(integral_image(x, 1), 1, torch.tensor([[0, 0, 0], [0, 1, 0], [0, 0, 0]]))[0, 1, 1].item()
        4.0
    """
    if isinstance(radius, int):
        if not 0 <= radius <= pad:
            raise ValueError(f"window radius must lie in [0, {pad}], got {radius}")
        k, o = 2 * radius + 1, pad - radius
        c = s[..., o:, o:] if o == 0 else s[..., o:-o, o:-o]
        return (c[..., k:, k:] - c[..., :-k, k:] - c[..., k:, :-k] + c[..., :-k, :-k]) / (k * k)
    H, W = radius.shape
    if s.ndim != 3 or s.shape[-2:] != (H + 2 * pad + 1, W + 2 * pad + 1):
        raise ValueError(f"integral image {tuple(s.shape)} does not match a {H}x{W} image padded by {pad}")
    r = radius.to(device=s.device, dtype=torch.long)
    if bool((r < 0).any()) or bool((r > pad).any()):
        raise ValueError(f"window radii must lie in [0, {pad}]")
    w = s.shape[-1]
    flat = s.reshape(s.shape[0], -1)
    cols = torch.arange(W, device=s.device)[None] + pad
    if H == 0 or W == 0:
        return s.new_zeros(s.shape[0], 0, W)
    # on the CPU blocks of rows side by side on its threads, each on one (the same values on any
    # number); elsewhere the whole frame at once
    step = ROW_BLOCK if s.device.type == "cpu" else H

    def block(start: int) -> torch.Tensor:  # rows start .. start + step of the result
        rb = r[start : start + step]
        rows = torch.arange(start, start + rb.shape[0], device=s.device)[:, None] + pad
        top, bottom, left, right = rows - rb, rows + rb + 1, cols - rb, cols + rb + 1

        def at(i: torch.Tensor, j: torch.Tensor) -> torch.Tensor:
            return flat[:, (i * w + j).reshape(-1)].reshape(-1, *rb.shape)

        tot = at(bottom, right) - at(top, right) - at(bottom, left) + at(top, left)
        return tot / (2 * rb + 1).square().double()

    return torch.cat(list(map_deterministic(block, range(0, H, step), s.device)), dim=1)
