import math

import numpy as np
import pytest
import torch
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel

from fusionnet.densify import (
    ConstantMean,
    GaussianLikelihood,
    GPDensifier,
    Matern52Kernel,
    PlaneMean,
    SpatialGreyKernel,
    SpatialKernel,
    ZeroMean,
    gp_posterior,
)


def _frame(H=40, W=56, density=0.08, seed=0, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    rows = torch.arange(H, dtype=dtype)[:, None]
    cols = torch.arange(W, dtype=dtype)[None]
    depth = 5 + 0.05 * rows + 0.03 * cols + (cols > W / 2) * 2.0
    grey = (0.3 + 0.4 * (cols > W / 2) + 0.05 * torch.rand(H, W, generator=g, dtype=dtype)).clamp(0, 1)
    mask = torch.rand(H, W, generator=g, dtype=dtype) < density
    return grey[None, None], (depth * mask)[None, None], depth[None, None]


def _naive(gp, grey, sparse):
    """Plain loops over patches; each patch's context window solved by scikit-learn."""
    n, c = gp.patch_size, gp.context
    H, W = grey.shape[-2:]
    g, s = grey[0, 0].numpy(), sparse[0, 0].numpy()
    ls = gp.kernel.lengthscale.detach().double().numpy()
    sv = gp.kernel.outputscale.item()
    nv = gp.noise_var.item()
    mean = np.zeros((H, W))
    var = np.zeros((H, W))
    for r0 in range(0, H, n):
        for c0 in range(0, W, n):
            rr, cc = np.nonzero(s[max(r0 - c, 0) : r0 + n + c, max(c0 - c, 0) : c0 + n + c] > 0)
            rr, cc = rr + max(r0 - c, 0), cc + max(c0 - c, 0)
            X = np.c_[rr - r0, cc - c0, g[rr, cc]]
            f = s[rr, cc]
            qr, qc = np.mgrid[r0 : min(r0 + n, H), c0 : min(c0 + n, W)]
            Q = np.c_[qr.ravel() - r0, qc.ravel() - c0, g[qr, qc].ravel()]
            m0 = f.mean()
            gpr = GaussianProcessRegressor(ConstantKernel(sv, "fixed") * RBF(ls, "fixed"), alpha=nv, optimizer=None)
            gpr.fit(X, f - m0)
            mu, sd = gpr.predict(Q, return_std=True)
            mean[qr, qc] = (mu + m0).reshape(qr.shape)
            var[qr, qc] = (sd**2).reshape(qr.shape)
    return mean, var


@pytest.mark.parametrize("size", [(32, 48), (37, 53)])  # exact tiling and ragged borders
def test_matches_naive_per_patch_sklearn(size):
    grey, sparse, _ = _frame(*size, density=0.1)
    # the plain exact GP (the window clamp is checked against this reference below)
    gp = GPDensifier(
        SpatialGreyKernel(k_p=16.0, k_i=0.04, outputscale=2.0),
        likelihood=GaussianLikelihood(0.05),
        clamp_to_window=False,
    )
    gp = gp.double()
    with torch.no_grad():
        out = gp.densify(grey, sparse)
    ref_m, ref_v = _naive(gp, grey, sparse)
    assert not out.prior_mask.any()
    np.testing.assert_allclose(out.depth[0, 0].numpy(), ref_m, atol=1e-6)
    np.testing.assert_allclose(out.variance[0, 0].numpy(), ref_v, atol=1e-6)


def test_module_equals_functional_on_one_patch():
    grey, sparse, _ = _frame(16, 16, density=0.2)
    gp = GPDensifier(context=0, clamp_to_window=False).double()
    with torch.no_grad():
        d, v = gp(grey, sparse)
        rr, cc = torch.nonzero(sparse[0, 0] > 0, as_tuple=True)
        x = torch.stack((rr.double(), cc.double(), grey[0, 0, rr, cc]), -1)[None]
        y = sparse[0, 0, rr, cc][None]
        qr, qc = torch.meshgrid(torch.arange(16.0), torch.arange(16.0), indexing="ij")
        q = torch.stack((qr.reshape(-1).double(), qc.reshape(-1).double(), grey[0, 0].reshape(-1)), -1)[None]
        m, var = gp_posterior(
            x, y, q, torch.tensor([x.shape[1]]), gp.kernel.lengthscale, gp.kernel.outputscale, gp.noise_var, y.mean(1)
        )
    assert torch.allclose(d.reshape(-1), m[0], atol=1e-9) and torch.allclose(v.reshape(-1), var[0], atol=1e-9)


def test_recovers_smooth_depth_and_variance_shrinks_near_data():
    grey, sparse, truth = _frame(48, 64, density=0.15)
    gp = GPDensifier(SpatialGreyKernel(k_p=25.0, k_i=0.01, outputscale=1.0)).double()
    with torch.no_grad():
        d, v = gp(grey, sparse)
    assert (d - truth).abs().median() < 0.05
    obs = sparse > 0
    assert v[obs].mean() < v[~obs].mean()
    assert d.dtype == torch.float64 and v.dtype == torch.float64


def test_empty_windows_get_prior_and_flag():
    grey, sparse, _ = _frame(32, 96, density=0.1)
    sparse[..., :, 48:] = 0  # right half: no LiDAR at all
    gp = GPDensifier().double()
    with torch.no_grad():
        out = gp.densify(grey, sparse)
    assert out.prior_mask[..., :, 72:].all() and not out.prior_mask[..., :, :40].any()
    prior_var = gp.kernel.outputscale.item()
    assert torch.allclose(out.variance[out.prior_mask], torch.tensor(prior_var, dtype=torch.float64))
    # the prior mean comes from the nearest patches with data, not zero
    assert out.depth[..., :, 80:].min() > 4.0
    with pytest.warns(UserWarning, match="no LiDAR pixel"):
        empty = gp.densify(grey, torch.zeros_like(sparse))
    assert empty.prior_mask.all() and torch.isfinite(empty.depth).all()


def test_nan_depth_is_missing_and_bad_input_raises():
    grey, sparse, _ = _frame()
    gp = GPDensifier().double()
    s2 = sparse.clone()
    s2[0, 0, 0, :10] = math.nan
    s2[0, 0, 1, :10] = math.inf
    with torch.no_grad():
        a, _ = gp(grey, torch.where(torch.isfinite(s2), s2, torch.zeros_like(s2)))
        b, _ = gp(grey, s2)
    assert torch.equal(a, b)
    with pytest.raises(ValueError, match="negative"):
        gp(grey, -sparse - 1)
    with pytest.raises(ValueError, match=r"\(B, 1, H, W\)"):
        gp(grey[0], sparse[0])
    with pytest.raises(ValueError, match="differ in shape"):
        gp(grey[..., :-1], sparse)
    with pytest.raises(TypeError, match="mean must be a PriorMean"):
        GPDensifier(mean="median")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="kernel must be a Kernel"):
        GPDensifier(kernel="cubic")  # type: ignore[arg-type]


@pytest.mark.parametrize("mean", [ZeroMean(), PlaneMean(), ConstantMean()])
@pytest.mark.parametrize("kernel", [SpatialGreyKernel(), SpatialKernel(), Matern52Kernel()])
def test_kernels_and_means_run_float32(kernel, mean):
    grey, sparse, truth = _frame(40, 56, density=0.1, dtype=torch.float32)
    gp = GPDensifier(kernel, mean=mean)
    with torch.no_grad():
        out = gp.densify(grey, sparse)
    assert out.depth.dtype == torch.float32 and torch.isfinite(out.depth).all() and (out.variance >= 0).all()
    assert out.stats.failed == 0
    assert (out.depth - truth).abs().median() < 0.5


def test_plane_mean_beats_constant_on_a_sloped_floor_far_from_data():
    H, W = 48, 48
    rows = torch.arange(H, dtype=torch.float64)[:, None].expand(H, W)
    truth = (2 + 0.2 * rows)[None, None]  # uniform grey, depth changing along the rows (a floor)
    grey = torch.full_like(truth, 0.5)
    sparse = torch.zeros_like(truth)
    sparse[..., ::12, :] = truth[..., ::12, :]  # sparse rings, as a 16-beam LiDAR sees a floor
    errs = {}
    for mean, prior in (("constant", ConstantMean()), ("plane", PlaneMean())):
        gp = GPDensifier(SpatialGreyKernel(k_p=4.0), mean=prior).double()
        with torch.no_grad():
            d, _ = gp(grey, sparse)
        errs[mean] = (d - truth).abs().mean().item()
    assert errs["plane"] < 0.5 * errs["constant"]


def test_fit_recovers_generating_hyperparameters():
    g = torch.Generator().manual_seed(0)
    P, N = 300, 40  # points dense enough (12 x 12 px windows) for the noise to be identifiable
    x = torch.rand(P, N, 3, generator=g, dtype=torch.float64) * torch.tensor([12.0, 12.0, 1.0], dtype=torch.float64)
    true = SpatialGreyKernel(k_p=16.0, k_i=0.09, outputscale=2.0).double()
    with torch.no_grad():
        K = true(x, x) + 0.01 * torch.eye(N, dtype=torch.float64)
        y = (torch.linalg.cholesky(K) @ torch.randn(P, N, 1, generator=g, dtype=torch.float64)).squeeze(-1)
    gp = GPDensifier(SpatialGreyKernel(k_p=50.0, k_i=0.01, outputscale=0.5), likelihood=GaussianLikelihood(0.3, 0.01))
    hist = gp.fit_points(x, y, torch.full((P,), N), iters=300, lr=0.1)
    assert hist[-1] < hist[0]
    assert gp.kernel.k_p.item() == pytest.approx(16.0, rel=0.15)
    assert gp.kernel.k_i.item() == pytest.approx(0.09, rel=0.2)
    assert gp.kernel.outputscale.item() == pytest.approx(2.0, rel=0.2)
    assert gp.noise_var.item() == pytest.approx(0.01, rel=0.3)
    assert next(gp.parameters()).dtype == torch.float32  # dtype restored


def test_fit_groups_patches_without_changing_the_objective():
    from fusionnet.densify import gp_log_marginal_likelihood

    g = torch.Generator().manual_seed(1)
    P, N = 120, 300  # 120 x 300^2 Gram entries: split into several groups by the 2M-entry budget
    x = torch.rand(P, N, 3, generator=g, dtype=torch.float64) * torch.tensor([32.0, 32.0, 1.0], dtype=torch.float64)
    y = torch.randn(P, N, generator=g, dtype=torch.float64)
    lengths = torch.randint(1, N + 1, (P,), generator=g)
    gp = GPDensifier().double()
    with torch.no_grad():
        ref = -gp_log_marginal_likelihood(x, y, lengths, gp.kernel, gp.noise_var).item() / int(lengths.sum())
    hist = gp.fit_points(x, y, lengths, iters=1)
    assert hist[0] == pytest.approx(ref, rel=1e-9)


def test_gather_patches_matches_a_per_window_loop():
    """The vectorised window compaction against a plain loop over windows and pixels."""
    import torch.nn.functional as F

    from fusionnet.densify.patches import gather_patches

    g = torch.Generator().manual_seed(3)
    grey = torch.rand(2, 1, 29, 43, generator=g)
    sparse = torch.where(torch.rand(2, 1, 29, 43, generator=g) < 0.15, torch.rand(2, 1, 29, 43, generator=g) + 1, 0.0)
    for n, c in ((8, 4), (8, 0), (6, 5), (4, 7)):
        pb = gather_patches(grey, sparse, n, c)
        gh, gw = -(-29 // n), -(-43 // n)
        gp_ = F.pad(F.pad(grey, (0, gw * n - 43, 0, gh * n - 29), mode="replicate"), (c,) * 4, mode="replicate")
        sp_ = F.pad(sparse, (c, gw * n - 43 + c, c, gh * n - 29 + c))
        p = 0
        for b in range(2):
            for i in range(gh):
                for j in range(gw):
                    gw_, sw_ = gp_[b, 0, i * n :, j * n :], sp_[b, 0, i * n :, j * n :]
                    k = n + 2 * c
                    ref = [(r - c, q - c, float(gw_[r, q]), float(sw_[r, q]))
                           for r in range(k) for q in range(k) if sw_[r, q] > 0]  # fmt: skip
                    L = int(pb.lengths[p])
                    assert L == len(ref)
                    got = torch.cat((pb.x_train[p, :L], pb.y_train[p, :L, None]), 1)
                    assert torch.allclose(got, torch.tensor(ref, dtype=got.dtype).reshape(-1, 4))
                    assert not pb.y_train[p, L:].any()
                    p += 1


def test_window_clamp_against_the_plain_gp():
    """The clamp keeps each patch's mean within its window's data range, leaves in-range means
    unchanged, and adds the squared shift to the variance; KITTI-like overshoot gives no negative depth."""
    from fusionnet.densify.patches import gather_patches, untile

    grey, sparse, _ = _frame(37, 53, density=0.1)
    sparse = torch.where(sparse > 0, sparse + 3 * torch.rand_like(sparse) * (torch.rand_like(sparse) < 0.2), sparse)
    noise = dict(likelihood=GaussianLikelihood(0.03))
    plain = GPDensifier(SpatialGreyKernel(k_p=60.0, k_i=1.0, outputscale=2.0), **noise, clamp_to_window=False)
    clamped = GPDensifier(SpatialGreyKernel(k_p=60.0, k_i=1.0, outputscale=2.0), **noise)
    with torch.no_grad():
        d0, v0 = (t.double() for t in plain(grey, sparse))
        d1, v1 = (t.double() for t in clamped(grey, sparse))
    pb = gather_patches(grey, sparse, 16, 8)
    real = torch.arange(pb.y_train.shape[1])[None] < pb.lengths[:, None]
    lo = untile(torch.where(real, pb.y_train, 1e9).amin(1)[:, None].expand(-1, 256), pb).double()
    hi = untile(torch.where(real, pb.y_train, -1e9).amax(1)[:, None].expand(-1, 256), pb).double()
    ref = torch.minimum(torch.maximum(d0, lo), hi)
    assert ((d0 < lo) | (d0 > hi)).any()  # the case arises
    torch.testing.assert_close(d1, ref, atol=1e-5, rtol=0)
    torch.testing.assert_close(v1, v0 + (d0 - ref) ** 2, atol=1e-4, rtol=1e-4)
    assert (d1 > 0).all()
