"""Procedural, seeded textures evaluated at world points (vectorised, deterministic on CPU)."""

from __future__ import annotations

import torch

from fusionnet.data.sim.scene import TEXTURES


def hash01(i: torch.Tensor, j: torch.Tensor, seed: int = 0) -> torch.Tensor:
    """Deterministic pseudo-random value in [0, 1) for integer lattice coordinates (int64 hash)."""
    h = (i.long() * 73856093) ^ (j.long() * 19349663) ^ (int(seed) * 83492791 + 0x9E3779B1)
    h = (h ^ (h >> 13)) * 1274126177
    h = h ^ (h >> 16)
    return (h & 0xFFFF).to(torch.float32) / 65536.0


def value_noise(x: torch.Tensor, y: torch.Tensor, cell: float, seed: int = 0) -> torch.Tensor:
    """Bilinear value noise with lattice spacing ``cell`` (metres), values in [0, 1)."""
    u, v = x / cell, y / cell
    i, j = torch.floor(u), torch.floor(v)
    fu, fv = u - i, v - j
    fu = fu * fu * (3 - 2 * fu)
    fv = fv * fv * (3 - 2 * fv)
    a, b = hash01(i, j, seed), hash01(i + 1, j, seed)
    c, d = hash01(i, j + 1, seed), hash01(i + 1, j + 1, seed)
    return (a * (1 - fu) + b * fu) * (1 - fv) + (c * (1 - fu) + d * fu) * fv


def _plain(x, y, z, seed):
    return 0.96 + 0.08 * value_noise(x + z, y + z, 0.25, seed)


def _tiles(x, y, z, seed):
    tx, ty = x / 0.4, y / 0.4  # 0.4 m tiles, per-tile brightness, dark grout
    tile = 0.9 + 0.2 * hash01(torch.floor(tx), torch.floor(ty), seed + 1)
    grout = ((tx - torch.floor(tx)) < 0.04) | ((ty - torch.floor(ty)) < 0.04)
    return torch.where(grout, torch.full_like(x, 0.45), tile)


def _grass(x, y, z, seed):
    return 0.55 + 0.5 * value_noise(x, y, 0.02, seed + 2) + 0.25 * value_noise(x, y, 0.3, seed + 3)


def _carpet(x, y, z, seed):
    return 0.85 + 0.3 * value_noise(x, y, 0.01, seed + 4)


def _paving(x, y, z, seed):
    by = y / 0.1  # 0.2 x 0.1 m bricks in offset rows, mortar lines
    row = torch.floor(by)
    bx = x / 0.2 + 0.5 * row.remainder(2)
    mortar = ((bx - torch.floor(bx)) < 0.06) | ((by - row) < 0.1)
    brick = 0.85 + 0.3 * hash01(torch.floor(bx), row, seed + 5)
    return torch.where(mortar, torch.full_like(x, 0.55), brick)


_FUNCS = {"plain": _plain, "tiles": _tiles, "grass": _grass, "carpet": _carpet, "paving": _paving}


def texture_value(kind: torch.Tensor, p: torch.Tensor, seed: int = 0) -> torch.Tensor:
    """Multiplicative texture factor (~1) for each point (R, 3) given its texture index (R,).

    Each texture is evaluated only on the points that carry it (one masked pass per texture kind).
    """
    out = torch.ones(p.shape[0], dtype=torch.float32, device=p.device)
    for name, fn in _FUNCS.items():  # the handful of texture kinds, not pixels
        m = kind == TEXTURES.index(name)
        if m.any():
            q = p[m].float()
            out[m] = fn(q[:, 0], q[:, 1], q[:, 2], seed)
    return out
