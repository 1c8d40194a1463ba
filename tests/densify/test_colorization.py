"""The colorization and joint bilateral fills against plain per-pixel loops (an independent build of
the same system / sum on a small image) and their basic properties."""

import math

import numpy as np
import pytest
import torch

from fusionnet.densify import ColorizationDensifier, JointBilateralDensifier, colorization_fill, joint_bilateral_fill


def _frame(h=7, w=9, seed=0):
    g = torch.Generator().manual_seed(seed)
    grey = torch.rand(1, 1, h, w, generator=g, dtype=torch.float64)
    sparse = torch.zeros(1, 1, h, w, dtype=torch.float64)
    keep = torch.rand(h, w, generator=g) < 0.25
    sparse[0, 0][keep] = 1 + 4 * torch.rand(int(keep.sum()), generator=g, dtype=torch.float64)
    return grey, sparse


def colorization_loop(grey: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Levin et al.'s system built pixel by pixel, solved densely (the NYU toolbox's recipe)."""
    H, W = grey.shape
    n = H * W
    A, b = np.zeros((n, n)), np.zeros(n)
    for y in range(H):
        for x in range(W):
            i = y * W + x
            A[i, i] = 1.0
            if depth[y, x] > 0:
                b[i] = depth[y, x]
                continue
            nbrs = [(y + dy, x + dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1)
                    if 0 <= y + dy < H and 0 <= x + dx < W]  # fmt: skip
            vals = np.array([grey[p] for p in nbrs])
            var = np.mean((vals - vals.mean()) ** 2) * 0.6
            others = [p for p in nbrs if p != (y, x)]
            sq = np.array([(grey[p] - grey[y, x]) ** 2 for p in others])
            var = max(var, sq.min() / -math.log(0.01), 2e-6)
            wts = np.exp(-sq / var)
            wts /= wts.sum()
            for p, wt in zip(others, wts, strict=True):
                A[i, p[0] * W + p[1]] -= wt
    return np.linalg.solve(A, b).reshape(H, W)


def bilateral_loop(grey, depth, r, ss, sr):
    H, W = grey.shape
    out = np.zeros((H, W))
    for y in range(H):
        for x in range(W):
            num = den = 0.0
            for v in range(max(0, y - r), min(H, y + r + 1)):
                for u in range(max(0, x - r), min(W, x + r + 1)):
                    if depth[v, u] > 0:
                        wt = math.exp(-((v - y) ** 2 + (u - x) ** 2) / (2 * ss**2)) * math.exp(
                            -((grey[v, u] - grey[y, x]) ** 2) / (2 * sr**2)
                        )
                        num, den = num + wt * depth[v, u], den + wt
            out[y, x] = num / den if den > 1e-12 else 0.0
    return out


def test_colorization_equals_the_loop_built_system():
    grey, sparse = _frame()
    ref = colorization_loop(grey[0, 0].numpy(), sparse[0, 0].numpy())
    got = colorization_fill(grey, sparse)[0, 0].numpy()
    assert np.abs(got - ref).max() < 1e-9
    known = sparse[0, 0] > 0
    assert torch.equal(torch.from_numpy(got)[known], sparse[0, 0][known])  # data kept exactly


def test_joint_bilateral_equals_the_loop():
    grey, sparse = _frame(10, 12, seed=1)
    ref = bilateral_loop(grey[0, 0].numpy(), sparse[0, 0].numpy(), 2, 1.5, 0.2)
    got = joint_bilateral_fill(grey, sparse, 2, 1.5, 0.2)[0, 0].numpy()
    have = ref > 0  # the rest: no return in the window, filled by the nearest return
    assert np.abs(got[have] - ref[have]).max() < 1e-9 and (got > 0).all()


@pytest.mark.parametrize("cls", [ColorizationDensifier, JointBilateralDensifier])
def test_modules_batch_dtype_and_constant_depth(cls):
    grey = torch.rand(2, 1, 24, 32)
    sparse = torch.zeros(2, 1, 24, 32)
    sparse[..., ::3, ::4] = 3.0
    depth, var = cls()(grey, sparse)
    assert var is None and depth.shape == sparse.shape and depth.dtype == torch.float32
    assert torch.allclose(depth, torch.full_like(depth, 3.0), atol=1e-4)


def test_bad_settings_are_named():
    with pytest.raises(ValueError, match="window must be odd"):
        JointBilateralDensifier(window=8)
    with pytest.raises(ValueError, match="sigma_r must be a number > 0"):
        JointBilateralDensifier(sigma_r=float("nan"))
    with pytest.raises(ValueError, match="min_var must be a number > 0"):
        ColorizationDensifier(min_var=0)
