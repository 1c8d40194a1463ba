"""Student-t observation noise (leave-one-out IRLS), the frame-range clamp of the fill mean, the
coarse DCT fill, and the honest hyperparameter selection on a hold-out inside the input rings."""

import copy
import math

import pytest
import torch

from fusionnet.data.frame import Frame
from fusionnet.densify import (
    DCTDensifier,
    FillMean,
    GaussianLikelihood,
    GPDensifier,
    SpatialGreyKernel,
    StudentTLikelihood,
    VarianceFactors,
)
from fusionnet.densify.exact_gp import student_t_noise
from fusionnet.densify.kernels import rbf_ard
from fusionnet.eval.holdout.inner import (
    calibrate_intervals,
    grid_search,
    merge_rows,
    scale_matched_split,
    score_splits,
    tied_with_best,
    variance_scale_for,
)
from fusionnet.geometry.extrinsics import Extrinsics
from fusionnet.geometry.pinhole import PinholeCamera


def _points(seed, n=12, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(1, n, 2, generator=g, dtype=dtype) * 6
    y = torch.sin(x[..., 0]) + 0.05 * torch.randn(1, n, generator=g, dtype=dtype)
    return x, y


def test_leave_one_out_residuals_match_refitting_without_the_point():
    """One IRLS step from sigma_n^2 uses e_i = [K^-1 r]_i / [K^-1]_ii; check e_i (recovered from the
    returned noise) against N brute-force GP fits that each leave point i out."""
    x, y = _points(0)
    ls, sv, nv, nu = torch.tensor([1.3, 1.3]), 1.0, torch.tensor(0.01, dtype=torch.float64), 4.0
    K = rbf_ard(x, x, ls, sv)
    real = torch.ones_like(y, dtype=torch.bool)
    noise = student_t_noise(K, y, real, nv, nu, 1, sv)[0]
    z2 = noise / nv * (nu + 1) - nu
    n = y.shape[1]
    for i in range(n):
        keep = torch.arange(n) != i
        Ki = K[0][keep][:, keep] + nv * torch.eye(n - 1, dtype=torch.float64)
        ks = K[0][keep, i]
        mean = ks @ torch.linalg.solve(Ki, y[0, keep])
        var = sv - ks @ torch.linalg.solve(Ki, ks) + nv
        assert float(z2[i]) == pytest.approx(float((y[0, i] - mean) ** 2 / var), rel=1e-6)


def test_an_outlier_gets_the_noise_and_no_longer_drags_its_window():
    H = W = 32
    depth = torch.full((1, 1, H, W), 10.0, dtype=torch.float64)
    sparse = torch.zeros_like(depth)
    sparse[..., ::3, ::2] = 10.0
    sparse[..., 15, 16] = 60.0  # a return through a gap to the background
    grey = torch.full_like(depth, 0.5)
    kw = dict(kernel=SpatialGreyKernel(k_p=16.0, k_i=0.1, outputscale=4.0), context=8)
    t_noise = StudentTLikelihood(noise_std=0.1, nu=4.0, irls_iters=2)
    gauss = GPDensifier(**kw, likelihood=GaussianLikelihood(0.1), clamp_to_window=False).double()(grey, sparse)[0]
    robust = GPDensifier(**kw, likelihood=t_noise, clamp_to_window=False).double()(grey, sparse)[0]
    near = (slice(None), slice(None), slice(13, 18), slice(14, 19))
    assert (gauss[near] - 10).abs().max() > 5  # the Gaussian GP reproduces the outlier and its halo
    assert (robust[near] - 10).abs().max() < 1.0
    # no outlier: the robust and the Gaussian GP agree closely
    sparse[..., 15, 16] = 10.0
    a = GPDensifier(**kw, likelihood=GaussianLikelihood(0.1)).double()(grey, sparse)[0]
    b = GPDensifier(**kw, likelihood=StudentTLikelihood(0.1)).double()(grey, sparse)[0]
    assert torch.allclose(a, b, atol=1e-3)


def test_student_t_works_in_float32_and_keeps_the_dtype():
    g = torch.Generator().manual_seed(3)
    grey = torch.rand(1, 1, 40, 56, generator=g)
    sparse = torch.zeros(1, 1, 40, 56)
    sparse[..., ::4, :] = 5 + 20 * torch.rand(1, 1, 10, 56, generator=g)
    d, v = GPDensifier(likelihood=StudentTLikelihood(0.06))(grey, sparse)
    assert d.dtype == v.dtype == torch.float32 and torch.isfinite(d).all() and (v >= 0).all()


def test_fill_mean_is_clamped_to_the_frames_data_range():
    class Overshoot(torch.nn.Module):
        def forward(self, grey, sparse):
            return torch.full_like(sparse, -50.0), None  # a fill far below any return

    grey = torch.rand(1, 1, 32, 48, generator=torch.Generator().manual_seed(0))
    sparse = torch.zeros_like(grey)
    sparse[..., ::6, ::3] = 7.0 + 3.0 * torch.rand(1, 1, 6, 16, generator=torch.Generator().manual_seed(1))
    obs = sparse[sparse > 0]
    with torch.no_grad():
        d, v = GPDensifier(mean=FillMean(Overshoot()))(grey, sparse)
        raw, _ = GPDensifier(mean=FillMean(Overshoot()), clamp_to_window=False)(grey, sparse)
    assert float(d.min()) >= float(obs.min()) - 1e-4 and float(d.max()) <= float(obs.max()) + 1e-4
    low = raw < 0
    assert low.any()  # the clamp is what keeps it valid
    assert bool((v[low] >= 0.99 * (float(obs.min()) - raw[low]) ** 2).all())  # the shift enters the variance


def test_coarse_dct_matches_full_resolution_on_a_smooth_field():
    H, W = 96, 160
    lin = torch.linspace(0, 1, H, dtype=torch.float64), torch.linspace(0, 1, W, dtype=torch.float64)
    r, c = torch.meshgrid(*lin, indexing="ij")
    field = 10 + 5 * torch.sin(2 * r) + 3 * c**2
    sparse = torch.zeros(1, 1, H, W, dtype=torch.float64)
    sparse[..., ::4, ::2] = field[::4, ::2]
    grey = torch.zeros_like(sparse)
    full, _ = DCTDensifier(s=10.0)(grey, sparse)
    coarse, _ = DCTDensifier(s=10.0, factor=4)(grey, sparse)
    assert float((full[0, 0] - field).abs().mean()) < 0.05
    assert float((coarse[0, 0] - field).abs().mean()) < 0.1
    assert DCTDensifier(s=10.0, factor=1)(grey, sparse)[0].equal(full)
    with pytest.raises(ValueError, match="factor"):
        DCTDensifier(factor=0)
    with pytest.raises(ValueError, match="s must be a number > 0"):
        DCTDensifier(s=-1.0)


def test_merge_rows_keeps_the_nearer_return():
    d = torch.tensor([[0.0, 5.0, 3.0], [4.0, 0.0, 2.0], [1.0, 1.0, 1.0], [0.0, 0.0, 7.0]])
    assert merge_rows(d, 2).tolist() == [[4.0, 5.0, 2.0], [1.0, 1.0, 1.0]]
    assert merge_rows(d, 3).tolist() == [[1.0, 1.0, 1.0]]  # the remainder row is dropped


def _ring_frame(seed=0, n_rings=16):
    """A synthetic 16-beam sweep in front of a 160 x 80 pinhole camera (rings 0.02 rad apart)."""
    g = torch.Generator().manual_seed(seed)
    cam = PinholeCamera([[200.0, 0, 80.0], [0, 200.0, 40.0], [0, 0, 1]], 160, 80)
    m = torch.tensor([[0.0, -1, 0, 0], [0, 0, -1, 0], [1, 0, 0, 0], [0, 0, 0, 1]])  # LiDAR -> optical
    ring = torch.arange(n_rings).repeat_interleave(300)
    az = torch.rand(len(ring), generator=g) * 0.7 - 0.35
    el = (ring.float() - n_rings / 2 + 0.5) * 0.02
    rng = 5 + 10 * torch.rand(len(ring), generator=g)
    pts = torch.stack((rng * torch.cos(az) * torch.cos(el), rng * torch.sin(az), rng * torch.sin(el)), 1)
    rgb = (torch.rand(80, 160, 3, generator=g) * 255).to(torch.uint8).numpy()
    return Frame(pts, rgb, cam, Extrinsics(m), ring=ring, name="f")


def test_scale_matched_split_never_reads_the_scored_rings():
    f = _ring_frame()
    a = scale_matched_split(f, 4)
    scored = f.ring % 4 != 0
    f.points[scored] = f.points[scored] * 3 + 7  # anything the scored rings hold
    b = scale_matched_split(f, 4)
    assert a.sparse.equal(b.sparse) and a.target.equal(b.target)
    assert a.sparse.shape == (40, 160) and (a.sparse > 0).any() and (a.target > 0).any()
    assert not ((a.sparse > 0) & (a.target > 0)).any()


def test_grid_search_and_variance_scale():
    f = _ring_frame(1)
    splits = [scale_matched_split(f, 2)]
    best, rows = grid_search(lambda p: DCTDensifier(s=p["s"], factor=2), {"s": [1e-3, 10.0, 1e6]}, splits)
    assert [r["rmse"] for r in rows] == sorted(r["rmse"] for r in rows) and best == {"s": rows[0]["s"]}
    z = torch.randn(100_000, generator=torch.Generator().manual_seed(0), dtype=torch.float64) * 3
    assert math.sqrt(variance_scale_for(z)) == pytest.approx(3.0, rel=0.02)


def test_spread_variance_is_large_where_a_window_straddles_two_surfaces():
    H, W = 32, 64
    sparse = torch.zeros(1, 1, H, W, dtype=torch.float64)
    sparse[..., ::4, :32] = 5.0
    sparse[..., ::4, 32:] = 40.0  # a depth edge at column 32
    grey = torch.full_like(sparse, 0.5)
    kw = dict(
        kernel=SpatialGreyKernel(k_p=16.0, k_i=0.1, outputscale=4.0),
        likelihood=GaussianLikelihood(0.1),
        clamp_to_window=False,
    )
    with torch.no_grad():
        _, v0 = GPDensifier(**kw).double()(grey, sparse)
        _, v1 = GPDensifier(**kw, variance_factors=VarianceFactors(spread=1.0)).double()(grey, sparse)
    extra = (v1 - v0)[0, 0]
    assert (extra >= -1e-9).all()
    assert float(extra[:, 30:34].mean()) > 10 * float(extra[:, :8].mean()) + 1.0  # at the edge, not on a plane
    with pytest.raises(ValueError, match="^spread must be"):
        VarianceFactors(spread=-1.0)


def test_calibrate_intervals_reaches_the_nominal_inner_coverage():
    f = _ring_frame(2)
    splits = [scale_matched_split(f, 2)]
    gp = GPDensifier(mean=FillMean(DCTDensifier(s=10.0, factor=2)), likelihood=StudentTLikelihood(0.1)).double()
    for s in splits:
        s.grey, s.sparse, s.target = s.grey.double(), s.sparse.double(), s.target.double()
    cal = calibrate_intervals(gp, splits)
    z = score_splits(gp, splits)["z"]
    assert float((z.abs() < 1).double().mean()) == pytest.approx(0.683, abs=0.01)
    assert cal["best"]["spread"] == gp.variance_factors.spread and len(cal["rows"]) > 1
    assert cal["best"]["scale"] == gp.variance_factors.scale


@pytest.mark.parametrize("max_points", [None, 5])
def test_fill_at_training_points_equals_gathering_the_fill(max_points):
    from fusionnet.densify.gp_terms import values_at_training_points
    from fusionnet.densify.patches import gather_patches

    g = torch.Generator().manual_seed(4)
    grey = torch.rand(2, 1, 37, 53, generator=g)
    sparse = torch.where(torch.rand(2, 1, 37, 53, generator=g) < 0.1, 1 + torch.rand(2, 1, 37, 53, generator=g), 0)
    fill = torch.rand(2, 1, 37, 53, generator=g)
    obs = sparse > 0
    pb = gather_patches(grey, sparse, 16, 8, max_points, obs)
    ref = gather_patches(grey, torch.where(obs, fill, torch.zeros_like(fill)), 16, 8, max_points, obs).y_train
    assert torch.equal(values_at_training_points(fill, pb), ref)


def test_fill_mean_windows_without_data_have_their_own_calibration():
    grey = torch.rand(1, 1, 64, 64, generator=torch.Generator().manual_seed(5))
    sparse = torch.zeros_like(grey)
    sparse[..., 40:, ::2] = 5.0 + 10.0 * torch.rand(1, 1, 24, 32, generator=torch.Generator().manual_seed(6))
    fill = FillMean(DCTDensifier(s=10.0, factor=2))
    with torch.no_grad():
        a = GPDensifier(mean=fill, variance_factors=VarianceFactors(2.0)).densify(grey, sparse)
        b = GPDensifier(mean=fill, variance_factors=VarianceFactors(2.0, prior_scale=50.0)).densify(grey, sparse)
    assert a.prior_mask[..., :8, :].all() and not a.prior_mask[..., 48:, :].any()
    pm = a.prior_mask
    assert torch.allclose(b.variance[pm], a.variance[pm] * 25.0) and torch.equal(b.variance[~pm], a.variance[~pm])
    with pytest.raises(ValueError, match="^prior_scale must be"):
        VarianceFactors(prior_scale=0.0)


def test_coarse_dct_scales_the_smoothing_by_factor_to_the_fourth():
    """At 1 / f resolution, ``s / f^4`` reproduces the full-resolution smoothing; ``s / f^2`` or
    ``s / f^6`` (an exponent off by two either way) are further from it."""
    H, W = 96, 160
    lin = torch.linspace(0, 1, H, dtype=torch.float64), torch.linspace(0, 1, W, dtype=torch.float64)
    r, c = torch.meshgrid(*lin, indexing="ij")
    field = 10 + 5 * torch.sin(6 * r) + 3 * torch.cos(5 * c)
    noisy = field + 0.5 * torch.randn(H, W, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    sparse = torch.zeros(1, 1, H, W, dtype=torch.float64)
    sparse[..., ::2, ::2] = noisy[::2, ::2]
    grey = torch.zeros_like(sparse)
    full, _ = DCTDensifier(s=100.0)(grey, sparse)

    def gap(s):
        return float((DCTDensifier(s=s, factor=2)(grey, sparse)[0] - full).abs().mean())

    assert gap(100.0) < 0.8 * min(gap(100.0 * 4), gap(100.0 / 4))


def test_tied_with_best_flags_settings_the_split_cannot_tell_apart():
    rows = [{"a": 1, "rmse": 2.0}, {"a": 2, "rmse": 2.0 + 1e-12}, {"a": 3, "rmse": 2.5}]
    assert [r["a"] for r in tied_with_best(rows)] == [1, 2]
    assert tied_with_best(rows[2:]) == rows[2:] and tied_with_best([]) == []


def test_cross_covariance_blocks_give_the_chunk_result(monkeypatch):
    """The cross-covariance is built and used in cache-sized blocks of a chunk: one patch per block
    and the whole chunk at once give the same depth and variance (Student-t noise and the spread
    term included, which slice the chunk's factors and residuals per block)."""
    import fusionnet.densify.gp_densifier as gd

    g = torch.Generator().manual_seed(3)
    grey = torch.rand(1, 1, 48, 64, generator=g)
    sparse = torch.zeros(1, 1, 48, 64)
    sparse[..., ::3, :] = 5 + 3 * torch.rand(1, 1, 16, 64, generator=g)
    sparse[..., 20:30, 30:40] = torch.where(sparse[..., 20:30, 30:40] > 0, 20.0, 0.0)  # an edge
    gp = GPDensifier(likelihood=StudentTLikelihood(0.3), variance_factors=VarianceFactors(spread=1.0))
    outs = []
    for block in (1, 10**9):
        monkeypatch.setattr(gd, "CROSS_BLOCK", block)
        with torch.inference_mode():
            outs.append(gp(grey, sparse))
    assert torch.allclose(outs[0][0], outs[1][0], atol=1e-5) and torch.allclose(outs[0][1], outs[1][1], atol=1e-5)


def test_leave_one_out_splits_read_only_the_sub_sensor():
    """Each inner split holds out one ring of ``ring % 2 == 0`` from the others of that sub-sensor
    (rows merged x2); the other rings never reach a split (moving them changes nothing)."""
    from fusionnet.data.readers.vlp16_sample import read_vlp16_sample
    from fusionnet.eval.holdout.inner import leave_one_out_splits, merge_rows
    from fusionnet.geometry.projection import project_to_depth_map
    from tests.conftest import VLP16_ROOT, need

    f = read_vlp16_sample(need(VLP16_ROOT))
    splits = leave_one_out_splits(f, 2, 2)
    rings = [int(s.name.split(":ring")[1]) for s in splits]  # rings outside the image are left out
    assert len(rings) >= 3 and rings == sorted(rings) and all(r % 2 == 0 for r in rings) and 4 in rings
    held = 4
    s = next(s for s in splits if s.name.endswith(f":ring{held}"))
    inp = (f.ring % 2 == 0) & (f.ring != held)
    assert torch.equal(s.sparse, merge_rows(project_to_depth_map(f.points[inp], f.camera, f.extrinsics), 2))
    assert s.sparse.shape[0] == f.grey.shape[0] // 2 and not ((s.sparse > 0) & (s.target > 0)).any()
    moved = copy.copy(f)
    moved.points = torch.where((f.ring % 2 == 1)[:, None], f.points * 0.5, f.points)  # odd rings changed
    for a, b in zip(splits, leave_one_out_splits(moved, 2, 2), strict=True):
        assert torch.equal(a.sparse, b.sparse) and torch.equal(a.target, b.target)
    with pytest.raises(ValueError, match="need 3"):
        leave_one_out_splits(f, 8, 2)
