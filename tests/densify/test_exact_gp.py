import numpy as np
import pytest
import torch
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel

from fusionnet.densify import gp_log_marginal_likelihood, gp_posterior, rbf_ard, robust_cholesky

LS = torch.tensor([3.0, 4.0, 0.2], dtype=torch.float64)
SV, NV = 2.5, 0.01


def _ragged(P=6, N=15, M=9, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(P, N, 3, generator=g, dtype=torch.float64) * torch.tensor([16.0, 16.0, 1.0], dtype=torch.float64)
    y = torch.randn(P, N, generator=g, dtype=torch.float64) + 5
    q = torch.rand(P, M, 3, generator=g, dtype=torch.float64) * torch.tensor([16.0, 16.0, 1.0], dtype=torch.float64)
    lengths = torch.tensor([15, 1, 7, 0, 12, 3])[:P]
    mean = y.mean(1)
    return x, y, q, lengths, mean


def test_matches_sklearn_on_ragged_batch():
    x, y, q, lengths, mean = _ragged()
    mu, var = gp_posterior(x, y, q, lengths, LS, SV, NV, mean)
    for p in range(x.shape[0]):
        n = int(lengths[p])
        if n == 0:
            assert torch.allclose(mu[p], mean[p].expand(q.shape[1]))
            assert torch.allclose(var[p], torch.full_like(var[p], SV))
            continue
        gpr = GaussianProcessRegressor(ConstantKernel(SV, "fixed") * RBF(LS.numpy(), "fixed"), alpha=NV, optimizer=None)
        gpr.fit(x[p, :n].numpy(), (y[p, :n] - mean[p]).numpy())
        m_ref, s_ref = gpr.predict(q[p].numpy(), return_std=True)
        np.testing.assert_allclose(mu[p].numpy(), m_ref + mean[p].item(), atol=1e-6)
        np.testing.assert_allclose(var[p].sqrt().numpy(), s_ref, atol=1e-6)


def test_padding_is_inert():
    x, y, q, lengths, mean = _ragged()
    mu, var = gp_posterior(x, y, q, lengths, LS, SV, NV, mean)
    for p in range(x.shape[0]):
        n = int(lengths[p])
        # unpadded: only the real points; garbage in the padding must not matter
        m1, v1 = gp_posterior(
            x[p : p + 1, :n], y[p : p + 1, :n], q[p : p + 1], lengths[p : p + 1], LS, SV, NV, mean[p : p + 1]
        )
        assert torch.allclose(m1[0], mu[p], atol=1e-10) and torch.allclose(v1[0], var[p], atol=1e-10)
    x2, y2 = x.clone(), y.clone()
    pad = torch.arange(x.shape[1])[None] >= lengths[:, None]
    x2[pad] = 123.0
    y2[pad] = -1e6
    m2, v2 = gp_posterior(x2, y2, q, lengths, LS, SV, NV, mean)
    assert torch.allclose(m2, mu, atol=1e-10) and torch.allclose(v2, var, atol=1e-10)


def test_lml_matches_sklearn():
    x, y, q, lengths, mean = _ragged()
    lml = gp_log_marginal_likelihood(
        x, y - mean[:, None], lengths, lambda a, b: rbf_ard(a, b, LS, SV), torch.tensor(NV, dtype=torch.float64)
    )
    ref = 0.0
    for p in range(x.shape[0]):
        n = int(lengths[p])
        if n == 0:
            continue
        gpr = GaussianProcessRegressor(ConstantKernel(SV, "fixed") * RBF(LS.numpy(), "fixed"), alpha=NV, optimizer=None)
        gpr.fit(x[p, :n].numpy(), (y[p, :n] - mean[p]).numpy())
        ref += gpr.log_marginal_likelihood_value_
    assert lml.item() == pytest.approx(ref, abs=1e-8)


def test_float32_dense_low_noise_is_rescued_never_nan():
    # duplicated points and tiny noise make K_y singular in float32
    x = torch.zeros(4, 30, 3)
    x[..., 0] = torch.arange(30.0).div(10).floor()  # many exact duplicates
    x[1] = torch.rand(30, 3)
    y = torch.randn(4, 30) + 10
    q = torch.rand(4, 5, 3)
    lengths = torch.tensor([30, 30, 30, 2])
    mu, var, st = gp_posterior(
        x, y, q, lengths, torch.tensor([50.0, 50.0, 10.0]), 4.0, 1e-9, y.mean(1), return_stats=True
    )
    assert torch.isfinite(mu).all() and torch.isfinite(var).all()
    assert st.jitter + st.float64 + st.failed >= 1 and st.systems == 4
    assert mu.dtype == torch.float32


def test_robust_cholesky_only_touches_failing_systems():
    good = torch.eye(3).expand(2, 3, 3).clone() * 2
    bad = torch.ones(1, 3, 3)
    K = torch.cat((good, bad))
    L, st = robust_cholesky(K, 1.0)
    assert torch.equal(L[:2], torch.linalg.cholesky(good))
    assert st.jitter == 1 and torch.isfinite(L).all()


def test_gradcheck_float64():
    x, y, q, lengths, mean = _ragged(P=2, N=5, M=3)
    lengths = torch.tensor([5, 3])
    ls = LS.clone().requires_grad_(True)
    sv = torch.tensor(SV, dtype=torch.float64, requires_grad=True)
    yy = y.clone().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda a, b, c: gp_posterior(x, c, q, lengths, a, b, NV, mean), (ls, sv, yy))


def test_bad_shapes():
    x, y, q, lengths, mean = _ragged()
    with pytest.raises(ValueError, match="y_train"):
        gp_posterior(x, y[:, :3], q, lengths, LS, SV, NV)
    with pytest.raises(ValueError, match="lengths"):
        gp_posterior(x, y, q, lengths[:2], LS, SV, NV)
    with pytest.raises(ValueError, match="x_query"):
        gp_posterior(x, y, q[:2], lengths, LS, SV, NV)
    with pytest.raises(ValueError, match="lengths must lie"):
        gp_posterior(x, y, q, lengths + 100, LS, SV, NV)


@pytest.mark.parametrize("n", [1, 5, 32, 33, 64, 100, 137])
def test_tril_inverse_matches_numpy_inverse(n):
    """The recursive blocked inverse against numpy's general inverse (float64), batch dims kept,
    and float32 keeps its dtype with float32-level accuracy."""
    from fusionnet.densify.exact_gp import tril_inverse

    g = torch.Generator().manual_seed(n)
    A = torch.randn(2, 3, n, n, generator=g, dtype=torch.float64)
    L = torch.linalg.cholesky(A @ A.transpose(-1, -2) + n * torch.eye(n, dtype=torch.float64))
    ref = torch.from_numpy(np.linalg.inv(L.numpy()))
    got = tril_inverse(L)
    assert got.shape == L.shape
    torch.testing.assert_close(got, ref, rtol=1e-10, atol=1e-12)
    assert torch.equal(torch.triu(got, 1), torch.zeros_like(got))  # exactly lower triangular
    got32 = tril_inverse(L.float())
    assert got32.dtype == torch.float32
    torch.testing.assert_close(got32.double(), ref, rtol=1e-4, atol=1e-6)
