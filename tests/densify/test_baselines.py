import importlib

import numpy as np
import pytest
import scipy.fft as sfft
import torch

from fusionnet.densify import (
    CPDensifier,
    DCTDensifier,
    MorphologicalDensifier,
    NearestDensifier,
    cp_reconstruct,
    cp_wopt,
    dct,
    dct2,
    idct,
    idct2,
    nearest_fill,
    smoothn,
)


@pytest.mark.parametrize("matrix", [True, False])
@pytest.mark.parametrize("n", [1, 2, 7, 16])
def test_dct_matches_scipy_and_inverts(n, matrix, monkeypatch):
    dct_mod = importlib.import_module("fusionnet.densify.dct")  # the package exports a function `dct`
    monkeypatch.setattr(dct_mod, "MATRIX_MAX", 10**9 if matrix else 0)  # both paths: GEMM and FFT
    x = torch.randn(3, n, dtype=torch.float64)
    np.testing.assert_allclose(dct(x).numpy(), sfft.dct(x.numpy(), norm="ortho"), atol=1e-12)
    assert torch.allclose(idct(dct(x)), x, atol=1e-12)
    y = torch.randn(5, 9, dtype=torch.float64)
    np.testing.assert_allclose(dct2(y).numpy(), sfft.dctn(y.numpy(), norm="ortho"), atol=1e-12)
    assert torch.allclose(idct2(dct2(y)), y, atol=1e-12)


@pytest.mark.parametrize("shape", [(1, 1), (2, 3), (7, 8), (9, 16), (12, 5)])
def test_blocked_dct_matches_scipy_in_block_order(shape):
    """The folded transforms equal scipy's 2-D DCT with even frequencies first (odd and even sizes,
    a batch dimension) and invert."""
    from fusionnet.densify.dct import block_order, dct2_blocked, idct2_blocked

    H, W = shape
    x = torch.randn(2, H, W, dtype=torch.float64)
    ref = sfft.dctn(x.numpy(), axes=(-2, -1), norm="ortho")[:, block_order(H).numpy()][:, :, block_order(W).numpy()]
    np.testing.assert_allclose(dct2_blocked(x).numpy(), ref, atol=1e-12)
    assert torch.allclose(idct2_blocked(dct2_blocked(x)), x, atol=1e-12)
    y = dct2_blocked(x.float())
    assert y.dtype == torch.float32 and float((y.double() - torch.from_numpy(ref)).abs().max()) < 1e-4


def test_smoothn_blocked_equals_plain(monkeypatch):
    """smoothn gives the same field whichever transform it iterates with (robust, weighted, GCV)."""
    ds = importlib.import_module("fusionnet.densify.dct_smoothing")
    g = torch.Generator().manual_seed(3)
    y = torch.randn(33, 40, generator=g, dtype=torch.float64).cumsum(0).cumsum(1) / 10
    w = (torch.rand(33, 40, generator=g) < 0.2).double()
    out = {}
    for lim in (1, 10**9):
        monkeypatch.setattr(ds, "BLOCKED_MIN", lim)
        out[lim] = [ds.smoothn(y, w, s, robust=True)[0] for s in (3.0, None)]
    for a, b in zip(out[1], out[10**9], strict=True):
        assert float((a - b).abs().max()) < 1e-9


@pytest.mark.parametrize("robust", [False, True])
def test_smoothn_spectral_iteration_equals_spatial(robust, monkeypatch):
    """The fixed-s iteration kept in the DCT domain (reading only the rows with data) gives the
    spatial iteration's field, with empty rows at the top and in the middle (as in a KITTI frame)
    and in float32 to its rounding."""
    ds = importlib.import_module("fusionnet.densify.dct_smoothing")
    g = torch.Generator().manual_seed(5)
    y = torch.randn(30, 44, generator=g, dtype=torch.float64).cumsum(0).cumsum(1) / 10 + 20
    w = (torch.rand(30, 44, generator=g) < 0.3).double()
    w[:9] = 0
    w[15:18] = 0
    y[2, 3] = 1e3  # an outlier on an empty row is ignored by both (weight 0)
    w[20, 5:9] = 0.5  # fractional weights (block means)
    spectral = {dt: ds.smoothn(y.to(dt), w.to(dt), 2.0, robust=robust)[0] for dt in (torch.float64, torch.float32)}
    monkeypatch.setattr(ds, "_use_matrix", lambda x, n: False)  # the spatial loop (same transforms)
    spatial = {dt: ds.smoothn(y.to(dt), w.to(dt), 2.0, robust=robust)[0] for dt in (torch.float64, torch.float32)}
    assert float((spectral[torch.float64] - spatial[torch.float64]).abs().max()) < 1e-9
    assert spectral[torch.float32].dtype == torch.float32
    assert float((spectral[torch.float32].double() - spatial[torch.float64]).abs().max()) < 1e-3


def _smooth_field(H=40, W=50, missing=0.8, seed=0):
    g = torch.Generator().manual_seed(seed)
    r = torch.arange(H, dtype=torch.float64)[:, None]
    c = torch.arange(W, dtype=torch.float64)[None]
    y = torch.sin(r / 7) + torch.cos(c / 9) + 0.05 * torch.randn(H, W, generator=g, dtype=torch.float64)
    mask = torch.rand(H, W, generator=g) >= missing
    return y, mask


def test_smoothn_matches_openpiv_with_fixed_s():
    openpiv = pytest.importorskip("openpiv.smoothn")
    y, mask = _smooth_field(missing=0.8)
    s = 3.0
    z, s_used = smoothn(y, mask.double(), s=s, max_iter=5000, tol=1e-11)
    yn = y.numpy().copy()
    yn[~mask.numpy()] = np.nan
    ref = openpiv.smoothn(yn, s=np.sqrt(s), MaxIter=5000, TolZ=1e-11)[0]  # openpiv's s is sqrt of Garcia's
    assert s_used == s
    np.testing.assert_allclose(z.numpy(), ref, atol=1e-6)


def test_smoothn_robust_ignores_outliers_and_gcv_runs():
    y, mask = _smooth_field(missing=0.5, seed=1)
    clean, _ = smoothn(y, mask.double(), s=5.0, max_iter=500, tol=1e-8)
    bad = y.clone()
    idx = torch.nonzero(mask)[::25]
    bad[idx[:, 0], idx[:, 1]] += 20.0
    plain, _ = smoothn(bad, mask.double(), s=5.0, max_iter=500, tol=1e-8)
    robust, _ = smoothn(bad, mask.double(), s=5.0, robust=True, max_iter=500, tol=1e-8)
    assert (robust - clean).abs().mean() < 0.2 * (plain - clean).abs().mean()
    z, s = smoothn(y, mask.double(), s=None)
    assert 1e-3 <= s <= 1e6 and torch.isfinite(z).all()
    with pytest.raises(ValueError, match="at least one"):
        smoothn(y, torch.zeros_like(y))


def test_cp_wopt_recovers_low_rank_tensor_half_missing():
    g = torch.Generator().manual_seed(0)
    factors = [torch.randn(d, 3, generator=g, dtype=torch.float64) for d in (30, 25, 4)]
    T = cp_reconstruct(factors)
    W = (torch.rand(T.shape, generator=g) < 0.5).double()
    est = cp_reconstruct(cp_wopt(T, W, 3, iters=500, seed=1))
    assert ((est - T).norm() / T.norm()).item() < 1e-3
    with pytest.raises(ValueError, match="rank"):
        cp_wopt(T, W, 0)


def test_cp_hand_gradient_matches_autograd():
    """The three-mode fast path's loss and gradient against autograd through einsum (non-binary
    weights, regularised), and a four-mode tensor still fits through the autograd path."""
    from fusionnet.densify.cp_completion import _three_mode_closure

    g = torch.Generator().manual_seed(3)
    T = torch.randn(7, 5, 3, generator=g, dtype=torch.float64)
    W = torch.rand(T.shape, generator=g, dtype=torch.float64) * (torch.rand(T.shape, generator=g) < 0.7)
    for const in (None, 0.7, 0.0):  # slice 0 sparse, or one constant weight (Gram path), or absent
        if const is not None:
            W[..., 0] = const
        for reg in (0.0, 0.3):
            fs = [torch.randn(d, 4, generator=g, dtype=torch.float64, requires_grad=True) for d in T.shape]
            loss = 0.5 * (W * (T - cp_reconstruct(fs))).square().sum() + 0.5 * reg * sum((f * f).sum() for f in fs)
            ref = torch.autograd.grad(loss, fs)
            hand = [f.detach().clone() for f in fs]
            got = _three_mode_closure(T, W, hand, reg)()
            assert abs(float(got) - loss.item()) < 1e-10 * loss.item()
            for f, r in zip(hand, ref, strict=True):
                torch.testing.assert_close(f.grad, r, rtol=1e-10, atol=1e-12)
    # float32 factors get float32 gradients
    hand = [f.detach().float() for f in fs]
    _three_mode_closure(T.float(), W.float(), hand, 0.3)()
    assert all(f.grad.dtype == torch.float32 for f in hand)
    torch.testing.assert_close(hand[0].grad.double(), ref[0], rtol=1e-4, atol=1e-4)
    T4 = cp_reconstruct([torch.randn(d, 2, generator=g, dtype=torch.float64) for d in (6, 5, 4, 3)])
    est = cp_reconstruct(cp_wopt(T4, torch.ones_like(T4), 2, iters=300, seed=1))
    assert ((est - T4).norm() / T4.norm()).item() < 1e-3


def test_nearest_matches_brute_force():
    g = torch.Generator().manual_seed(0)
    s = torch.zeros(1, 1, 15, 20, dtype=torch.float64)
    pts = torch.randperm(300, generator=g)[:12]
    s.view(-1)[pts] = torch.arange(1, 13, dtype=torch.float64)
    out = nearest_fill(s)[0, 0]
    rr, cc = torch.nonzero(s[0, 0] > 0, as_tuple=True)
    for r in range(15):
        for c in range(20):
            d2 = (rr - r) ** 2 + (cc - c) ** 2
            best = d2 == d2.min()
            assert out[r, c] in s[0, 0, rr[best], cc[best]]


def _blocks(dtype=torch.float32):
    """A near box (5 m) in front of a far wall (20 m), sampled on sparse rows."""
    truth = torch.full((1, 1, 64, 96), 20.0, dtype=dtype)
    truth[..., 20:50, 30:60] = 5.0
    sparse = torch.zeros_like(truth)
    sparse[..., ::4, ::2] = truth[..., ::4, ::2]
    grey = torch.where(truth < 10, 0.8, 0.2).to(dtype)
    return grey, sparse, truth


@pytest.mark.parametrize(
    "module", [NearestDensifier(), DCTDensifier(s=1.0), MorphologicalDensifier(), CPDensifier(rank=8, iters=100)]
)
def test_baselines_share_the_interface_and_fill_densely(module):
    grey, sparse, truth = _blocks()
    with torch.no_grad():
        depth, var = module(grey, sparse)
    assert var is None and depth.shape == truth.shape and depth.dtype == truth.dtype
    assert torch.isfinite(depth).all() and (depth > 0).all()
    assert (depth - truth).abs().median() < 1.0
    with pytest.raises(ValueError, match=r"\(B, 1, H, W\)"):
        module(grey[0], sparse[0])


def test_morphological_prefers_near_surfaces_at_edges():
    grey, sparse, truth = _blocks()
    depth, _ = MorphologicalDensifier()(grey, sparse)
    # inside the box, far from its border, IP-Basic recovers the near depth
    assert (depth[..., 25:45, 35:55] - 5.0).abs().max() < 0.5
    with pytest.raises(ValueError, match="max_depth"):
        MorphologicalDensifier(max_depth=10.0)(grey, sparse)


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16, torch.float32, torch.float64])
def test_dct_keeps_dtype_and_inverts(dtype):
    """The matrix path serves half precisions too (the FFT path has no CPU half kernels)."""
    x = torch.randn(8, 12, dtype=torch.float64)
    y = dct2(x.to(dtype))
    assert y.dtype == dtype
    tol = {torch.float16: 5e-3, torch.bfloat16: 5e-2}.get(dtype, 1e-5)
    np.testing.assert_allclose(y.double().numpy(), sfft.dctn(x.numpy(), norm="ortho"), atol=tol * 10)
    assert float((idct2(y).double() - x).abs().max()) < tol * 10
