"""The GP composed of parts: a kernel that overrides only its covariance, a likelihood with
per-point noise and a prior mean, each a class of its own, change the GP's result exactly as the
plain exact-GP formulas (:func:`fusionnet.densify.gp_posterior`, computed here per patch) say."""

import pytest
import torch

from fusionnet.cli.compose import MOVED_GP_SETTINGS, densifier_config
from fusionnet.densify import (
    ConstantMean,
    FillMean,
    GaussianLikelihood,
    GPDensifier,
    PriorMean,
    SpatialGreyKernel,
    SpatialKernel,
    gp_fill,
    gp_posterior,
)
from fusionnet.densify.kernels import Kernel, generic_grid_cross
from fusionnet.densify.patches import gather_patches


class LaplaceKernel(Kernel):
    """exp(-|x - x'|_1 / l): only the covariance is overridden."""

    def __init__(self, scale: float = 4.0):
        super().__init__([scale], 1.5, (0, 1))

    @property
    def lengthscale(self):
        return torch.nn.functional.softplus(self.raw_lengthscale).expand(2)

    def covariance(self, x1, x2):
        d = (x1[..., :, None, :] - x2[..., None, :, :]).abs().sum(-1) / self.lengthscale[0]
        return self.outputscale * torch.exp(-d)


def _pixel_grid(n: int) -> torch.Tensor:
    """(n * n, 2) (row, col) of a patch's pixels, row-major (the reference's query points)."""
    q = torch.arange(n, dtype=torch.float64)
    return torch.stack((q[:, None].expand(n, n).reshape(-1), q[None, :].expand(n, n).reshape(-1)), -1)


def _patch(image: torch.Tensor, p: int, cols: int, n: int) -> torch.Tensor:
    """Patch ``p`` (row-major over a grid ``cols`` patches wide) of a (1, 1, H, W) image, flattened."""
    i, j = divmod(p, cols)
    return image[0, 0, i * n : (i + 1) * n, j * n : (j + 1) * n].reshape(-1)


def _frame(seed=0, H=32, W=32, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    grey = torch.rand(1, 1, H, W, generator=g, dtype=dtype)
    sparse = torch.zeros(1, 1, H, W, dtype=dtype)
    sparse[..., ::3, ::2] = 4 + 3 * torch.rand(1, 1, (H + 2) // 3, W // 2, generator=g, dtype=dtype)
    return grey, sparse


@pytest.mark.parametrize(
    "kernel",
    [SpatialGreyKernel(16.0, 0.05, 2.0), SpatialKernel(9.0), SpatialGreyKernel(16.0, 0.05, 2.0, k_p_rows=40.0)],
)
def test_the_rbf_grid_fast_path_equals_the_generic_cross_covariance(kernel):
    g = torch.Generator().manual_seed(1)
    x = torch.cat(
        (
            torch.rand(5, 7, 2, generator=g, dtype=torch.float64) * 16,
            torch.rand(5, 7, 1, generator=g, dtype=torch.float64),
        ),
        -1,
    )
    qg = torch.rand(5, 16 * 16, generator=g, dtype=torch.float64)
    real = torch.arange(7)[None] < torch.tensor([7, 3, 1, 5, 6])[:, None]
    kernel = kernel.double()
    with torch.no_grad():
        fast = kernel.cross_on_grid(x, qg, 16, real)
        generic = generic_grid_cross(kernel, x, qg, 16, real)
    assert torch.allclose(fast, generic, rtol=1e-10, atol=1e-14)


def test_a_kernel_overriding_only_its_covariance_is_the_gp_of_that_covariance():
    """No flag to set: the GP's cross-covariance on the patch grid follows the overridden covariance
    (not the RBF's separable form), and each patch equals the exact GP of that kernel."""
    grey, sparse = _frame()
    gp = GPDensifier(LaplaceKernel(), likelihood=GaussianLikelihood(0.1), context=0, clamp_to_window=False).double()
    with torch.no_grad():
        out = gp.densify(grey, sparse)
        pb = gather_patches(grey, sparse, 16, 0, None)
        n, xq = 16, _pixel_grid(16)
        for p in range(pb.lengths.numel()):
            k = int(pb.lengths[p])
            x, y = pb.x_train[p : p + 1, :k, :2], pb.y_train[p : p + 1, :k]
            K = gp.kernel.covariance(x, x)[0] + gp.noise_var * torch.eye(k, dtype=torch.float64)
            Ks = gp.kernel.covariance(x, xq[None])[0]
            m = y.mean()
            mu = m + Ks.T @ torch.linalg.solve(K, y[0] - m)
            assert torch.allclose(_patch(out.depth, p, pb.grid[1], n), mu, atol=1e-9)


class OneLoudPoint(GaussianLikelihood):
    """The base noise everywhere but at one training point (index 0 of every window), 1e8 m^2 there."""

    def window_noise(self, K, r, real, signal_var):
        noise = super().window_noise(K, r, real, signal_var).expand(r.shape).clone()
        noise[:, 0] = 1e8
        return noise


def test_a_likelihood_with_per_point_noise_drops_the_loud_point():
    """Huge noise on one point of each window: the GP equals the exact GP of the window without
    that point (the other points' mean as prior mean, which the loud point still enters)."""
    grey, sparse = _frame(2)
    kern = SpatialGreyKernel(16.0, 0.05, 2.0)
    gp = GPDensifier(kern, likelihood=OneLoudPoint(0.1), context=0, clamp_to_window=False).double()
    with torch.no_grad():
        out = gp.densify(grey, sparse)
        pb = gather_patches(grey, sparse, 16, 0, None)
        n, xq = 16, _pixel_grid(16)
        for p in range(pb.lengths.numel()):
            k = int(pb.lengths[p])
            m = pb.y_train[p, :k].mean()
            x, y = pb.x_train[p : p + 1, 1:k], pb.y_train[p : p + 1, 1:k]
            xs = torch.cat((xq, pb.query_grey[p][:, None]), -1)[None]
            mu, _ = gp_posterior(x, y, xs, torch.tensor([k - 1]), gp.kernel.lengthscale, gp.kernel.outputscale,
                                 gp.noise_var, m[None])  # fmt: skip
            assert torch.allclose(_patch(out.depth, p, pb.grid[1], n), mu[0], atol=1e-6)


class OffsetMean(PriorMean):
    """The window mean plus a constant: far from data (large context-free gaps) the GP returns it."""

    def __init__(self, offset: float):
        super().__init__()
        self.offset = offset
        self.inner = ConstantMean()

    def forward(self, pb, grey, sparse, log_depth):
        mt, mq = self.inner(pb, grey, sparse, log_depth)
        return mt + self.offset, mq + self.offset


def test_a_new_prior_mean_is_one_class():
    grey, sparse = _frame(3, W=64)
    sparse[..., 20:] = 0  # a band without data: far from it the GP returns its prior mean
    kern = SpatialGreyKernel(4.0, 0.05, 1.0)
    with torch.no_grad():
        base = gp_fill(grey, sparse, kernel=kern, context=0, clamp_to_window=False)
        shifted = gp_fill(grey, sparse, kernel=kern, mean=OffsetMean(5.0), context=0, clamp_to_window=False)
    d = shifted.depth - base.depth
    obs = sparse[0, 0] > 0
    assert float(d[0, 0][obs].abs().max()) < 0.2  # at the returns the data win over the prior
    # the windows of the empty band borrow their neighbours' prior mean, shifted by the offset
    empty = shifted.prior_mask[0, 0]
    assert empty.any() and torch.allclose(d[0, 0][empty], torch.tensor(5.0, dtype=d.dtype), atol=1e-9)


def test_gp_fill_is_the_module_without_gradients():
    grey, sparse = _frame(4)
    gp = GPDensifier(SpatialGreyKernel(16.0, 0.05, 2.0)).double()
    with torch.no_grad():
        ref = gp.densify(grey, sparse)
    out = gp_fill(grey, sparse, kernel=SpatialGreyKernel(16.0, 0.05, 2.0).double())
    # (the module's noise parameter is float64 after .double(), gp_fill's float32: equal to rounding)
    assert torch.allclose(out.depth, ref.depth, atol=1e-6) and torch.allclose(out.variance, ref.variance, atol=1e-6)
    assert not out.depth.requires_grad


def test_a_config_with_the_old_flat_gp_settings_is_one_clear_error(tmp_path):
    path = tmp_path / "gp_old.yaml"
    path.write_text("defaults:\n  - gp_robust\n  - _self_\nnoise_std: 0.3\nvariance_scale: 0.5\n")
    with pytest.raises(
        ValueError,
        match=r"older fusionnet.*noise_std -> likelihood.noise_std.*variance_scale -> variance_factors.scale",
    ):
        densifier_config(str(path))
    assert set(MOVED_GP_SETTINGS) >= {"noise_std", "spread_variance", "prior_variance_scale", "prior"}
    renamed = tmp_path / "gp_calibration.yaml"  # a 0.3 pre-release's fitted config
    renamed.write_text("defaults:\n  - gp_robust\n  - _self_\ncalibration:\n  scale: 0.5\n")
    with pytest.raises(ValueError, match=r"gp_calibration.yaml: .*move calibration -> variance_factors \(or refit\)$"):
        densifier_config(str(renamed))
    ok = tmp_path / "gp_new.yaml"
    ok.write_text(
        "defaults:\n  - gp_robust\n  - _self_\nlikelihood:\n  noise_std: 0.5\nvariance_factors:\n  scale: 0.5\n"
    )
    node = densifier_config(str(ok))
    assert node.likelihood.noise_std == 0.5 and node.likelihood.irls_iters == 2 and node.variance_factors.scale == 0.5


class BadFill(torch.nn.Module):
    def __init__(self, kind):
        super().__init__()
        self.kind = kind

    def forward(self, grey, sparse):
        if self.kind == "nan":
            return torch.full_like(sparse, float("nan")), None
        if self.kind == "shape":
            return sparse[..., :-1], None
        return sparse.sum()


@pytest.mark.parametrize(
    ("kind", "msg"), [("nan", "non-finite depths"), ("shape", "for an input of"), ("scalar", "must return")]
)
def test_a_fill_mean_whose_prior_misbehaves_is_one_error_naming_it(kind, msg):
    grey, sparse = _frame(5)
    with pytest.raises(ValueError, match=f"densifier BadFill .*{msg}|densifier BadFill must return"):
        GPDensifier(mean=FillMean(BadFill(kind))).double()(grey, sparse)
