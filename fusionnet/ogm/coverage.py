"""Beam coverage of a sweep on the floor grid (SPEC §4 items 8 and 10): per cell, how low a beam
passed over it on its way to a return.

A return certifies the cells its beam crossed as free only up to the beam's height there: a beam
that passes 0.4 m above a cell (the blind spot, or on its way to a wall) says nothing about a 0.2 m
box in it, while one that grazes the floor (near its own floor return) rules out every obstacle
taller than a few centimetres. :func:`pass_height` gives that height per cell, the input of the
current sweep's and the memory's free evidence (:mod:`fusionnet.ogm.memory`). The beam's path is
clear in 3-D (it reached its return), so no cell blocks it; only the stretch of each beam lower
than ``max_height`` is traced (the last quarter of a floor return's beam at the paper's rig),
which keeps a sweep at a few milliseconds.
"""

from __future__ import annotations

import math

import torch

from fusionnet.ogm.grid import GridSpec


def pass_height(
    points: torch.Tensor, h_l: float, spec: GridSpec, max_height: float = 0.2, chunk: int = 8192
) -> torch.Tensor:
    """Lowest height (m above the floor) at which a beam crossed each cell, where below ``max_height``.

    Rays go in a straight line from the LiDAR centre (height ``h_l``) to each finite return; each
    ray is sampled every half cell over the stretch where it is lower than ``max_height``, and its
    return's own cell gets the return's height (clamped at 0).

    Args:
        points: (N, 3) returns in the LiDAR frame (non-finite ones are ignored).
        h_l: LiDAR height above the floor (m).

    Returns:
        (X, Y) float32, ``inf`` where no beam passed lower than ``max_height``.

    Example:
        >>> spec = GridSpec(0.5, 10.0)
        >>> pts = torch.tensor([[4.0, 0.0, -1.0]])  # a floor return 4 m ahead, LiDAR 1 m up
        >>> h = pass_height(pts, 1.0, spec, max_height=0.5)
        >>> round(float(h[18, 10]), 2), round(float(h[17, 10]), 2), bool(torch.isinf(h[12, 10]))
        (0.0, 0.06, True)
    """
    if points.ndim != 2 or points.shape[-1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {tuple(points.shape)}")
    n = spec.cells
    dev = points.device
    out = torch.full((n * n + 1,), math.inf, dtype=torch.float32, device=dev)
    pts = points[torch.isfinite(points).all(1)].float()
    h_end = pts[:, 2] + h_l
    low = (h_end < max_height) & (pts[:, :2].abs() <= spec.size / 2).all(1)
    pts, h_end = pts[low], h_end[low]
    if pts.shape[0] == 0:
        return out[:-1].view(n, n)
    r = torch.linalg.vector_norm(pts[:, :2], dim=1).clamp_min(1e-6)
    # the beam is below max_height from t0 on (all the way when the LiDAR itself is that low)
    drop = (h_l - h_end).clamp_min(1e-6)
    t0 = (r * (h_l - max_height) / drop).clamp(0.0) if h_l > max_height else torch.zeros_like(r)
    t0 = torch.minimum(t0, r)
    step = spec.resolution / 2
    half, res = spec.size / 2, spec.resolution
    order = torch.argsort(r - t0)
    seg = (r - t0)[order]
    for s in range(0, pts.shape[0], chunk):
        idx = order[s : s + chunk]
        k = int(math.ceil(float(seg[min(s + chunk, len(seg)) - 1]) / step)) + 1
        u = torch.arange(k, dtype=torch.float32, device=dev) * step  # distance back from the return
        t = (r[idx, None] - u[None]).clamp_min(0)
        ok = t >= t0[idx, None]
        dn = pts[idx, :2] / r[idx, None]
        ci = torch.floor((dn[:, 0:1] * t).add_(half).div_(res))
        cj = torch.floor((dn[:, 1:2] * t).add_(half).div_(res))
        ok &= (ci >= 0) & (ci < n) & (cj >= 0) & (cj < n)
        cell = torch.where(ok, ci * n + cj, float(n * n)).long()
        z = h_l - drop[idx, None] * (t / r[idx, None])
        out.scatter_reduce_(0, cell.reshape(-1), z.clamp_min(0).reshape(-1), "amin")
    return out[:-1].view(n, n)
