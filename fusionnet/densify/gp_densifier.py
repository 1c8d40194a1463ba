"""The batched exact-GP densifier (SPEC §3): sparse LiDAR depth + grey image -> dense depth and variance."""

from __future__ import annotations

import math
import warnings

import torch
import torch.nn.functional as F
from torch import nn

from fusionnet.densify.exact_gp import (
    SolveStats,
    factor_systems,
    gp_log_marginal_likelihood,
    posterior_from_factors,
    student_t_noise,
)
from fusionnet.densify.gp_terms import (
    SPREAD_PRIOR,
    DensifyOutput,
    check_gp_settings,
    local_spread,
    values_at_training_points,
    window_means,
)
from fusionnet.densify.kernels import KERNELS, Kernel, SpatialGreyKernel, grid_cross_covariance, inv_softplus
from fusionnet.densify.patches import (
    check_inputs,
    chunk_spans,
    clamp_to_frame_range,
    clamp_to_window_range,
    clean_sparse,
    fill_from_neighbours,
    gather_patches,
    half_in_float32,
    patch_flags_image,
    tile,
    untile,
)
from fusionnet.threads import map_deterministic

MEANS = ("constant", "zero", "plane", "fill")
CROSS_BLOCK = 1 << 18  # kernel entries per block of the cross-covariance (1 MiB in float32)
NOISE_MODELS = ("gaussian", "student_t")


class GPDensifier(nn.Module):
    """Patch-wise exact GP resolution matching (the paper's method, SPEC §3).

    Args:
        kernel: a :class:`~fusionnet.densify.kernels.Kernel` or a name in ``KERNELS``
            (default: the paper's spatial x grey kernel).
        noise_std: initial observation noise ``sigma_n`` (m).
        noise_floor: lower bound of ``sigma_n`` (m); at least the sensor's range noise.
        patch_size: n (default 16).
        context: pixels of context on each side (default n // 2).
        mean: prior mean: ``constant`` (window mean, the paper's), ``zero``, ``plane``, or ``fill``:
            the global dense fill of ``prior`` (the GP then models that fill's residual; far from
            data it falls back on the fill, and patch seams disappear).
        prior: a densifier giving the ``fill`` mean (e.g. :class:`~fusionnet.densify.GuidedDensifier`).
        log_depth: model log-depth: depths are positive by construction; the output is the
            log-normal measurement's median ``exp(m)`` (``log_estimate="median"``, never inflated far
            from data) or mean ``exp(m + s/2)``, and its variance ``(e^s - 1) e^(2m + s)`` (which then
            includes the noise: :attr:`predictive_noise_var` is 0).
        variance_scale: calibration factor of the predictive variance (log space when
            ``log_depth``), fitted on input-only ring hold-out (``fusionnet-fit``).
        clamp_to_window: keep each patch's mean within its window's data range (the clamped amount
            added to the variance); with the ``fill`` mean, within the frame's data range.
        noise_model: ``gaussian`` (the paper's) or ``student_t``: heavy-tailed observation noise
            with ``nu`` degrees of freedom, by ``irls_iters`` reweighting steps on leave-one-out
            residuals (:func:`~fusionnet.densify.exact_gp.student_t_noise`): a return through a gap
            or a mixed pixel no longer drags its window. Type-II ML (:meth:`fit`) stays Gaussian.
        spread_variance: adds this times the local spread of the window's data around the
            prediction (kernel-weighted mean squared difference) to the variance: large where a
            window straddles two surfaces, which is where real errors are large (the GP's own
            variance depends on the data's positions only). Calibrated with ``variance_scale`` by
            ``fusionnet-fit --objective holdout``.
        prior_variance_scale: with the ``fill`` mean, the calibration factor of windows without
            data (default ``variance_scale``): their variance ``sigma_f^2`` stands for the fill's own
            error there, a different error from the GP's near data, so it is calibrated on its own.
        chunk_size: patches solved together (bounds memory; bucketed by their number of points).
        max_points: optional cap on training points per window (nearest the patch centre).
        kernel_kwargs: passed to the kernel class when ``kernel`` is a name.

    Example:
        >>> gp = GPDensifier()
        >>> grey = torch.rand(1, 1, 32, 48); sparse = torch.zeros(1, 1, 32, 48)
        >>> sparse[..., ::4, ::4] = 5.0
        >>> depth, var = gp(grey, sparse)
        >>> depth.shape, bool((depth - 5).abs().max() < 1e-3)
        (torch.Size([1, 1, 32, 48]), True)
    """

    def __init__(
        self,
        kernel: Kernel | str | None = None,
        noise_std: float = 0.05,
        noise_floor: float = 0.03,
        patch_size: int = 16,
        context: int | None = None,
        mean: str = "constant",
        chunk_size: int = 128,
        max_points: int | None = None,
        kernel_kwargs: dict | None = None,
        prior: nn.Module | None = None,
        log_depth: bool = False,
        variance_scale: float = 1.0,
        log_estimate: str = "median",
        clamp_to_window: bool = True,
        noise_model: str = "gaussian",
        nu: float = 4.0,
        irls_iters: int = 2,
        spread_variance: float = 0.0,
        prior_variance_scale: float | None = None,
    ):
        super().__init__()
        check_gp_settings(
            noise_std=noise_std, noise_floor=noise_floor, patch_size=patch_size, context=context,
            chunk_size=chunk_size, max_points=max_points, variance_scale=variance_scale, nu=nu,
            irls_iters=irls_iters, spread_variance=spread_variance, prior_variance_scale=prior_variance_scale,
        )  # fmt: skip
        if noise_model not in NOISE_MODELS:
            raise ValueError(f"unknown noise_model {noise_model!r}; known: {NOISE_MODELS}")
        if nu <= 0 or irls_iters < 0:
            raise ValueError(f"need nu > 0 and irls_iters >= 0, got {nu}, {irls_iters}")
        self.noise_model, self.nu, self.irls_iters = noise_model, float(nu), int(irls_iters)
        if spread_variance < 0:
            raise ValueError(f"spread_variance must be >= 0, got {spread_variance}")
        self.spread_variance = float(spread_variance)
        if prior_variance_scale is not None and prior_variance_scale <= 0:
            raise ValueError(f"prior_variance_scale must be positive, got {prior_variance_scale}")
        self.prior_variance_scale = float(variance_scale if prior_variance_scale is None else prior_variance_scale)
        self.clamp_to_window = bool(clamp_to_window)
        if log_estimate not in ("median", "mean"):
            raise ValueError(f"log_estimate must be 'median' or 'mean', got {log_estimate!r}")
        self.log_estimate = log_estimate
        if mean == "fill" and prior is None:
            raise ValueError("mean='fill' needs a prior densifier (prior=...)")
        if variance_scale <= 0:
            raise ValueError(f"variance_scale must be positive, got {variance_scale}")
        self.prior = prior
        self.log_depth = bool(log_depth)
        self.variance_scale = float(variance_scale)
        if isinstance(kernel, str):
            if kernel not in KERNELS:
                raise ValueError(f"unknown kernel {kernel!r}; known: {sorted(KERNELS)}")
            kernel = KERNELS[kernel](**(kernel_kwargs or {}))
        if kernel is None:
            kernel = SpatialGreyKernel(**(kernel_kwargs or {}))
        if not isinstance(kernel, Kernel):
            raise TypeError(f"kernel must be a Kernel or one of {sorted(KERNELS)}, got {type(kernel).__name__}")
        self.kernel: Kernel = kernel
        if mean not in MEANS:
            raise ValueError(f"unknown prior mean {mean!r}; known: {MEANS}")
        if patch_size < 2:
            raise ValueError(f"patch_size must be >= 2, got {patch_size}")
        if noise_std < noise_floor:
            raise ValueError(f"noise_std {noise_std} is below noise_floor {noise_floor}")
        self.noise_floor = float(noise_floor)
        self.raw_noise = nn.Parameter(torch.tensor(inv_softplus(max(noise_std**2 - noise_floor**2, 1e-8))))
        self.patch_size = int(patch_size)
        self.context = self.patch_size // 2 if context is None else int(context)
        self.mean = mean
        self.chunk_size = int(chunk_size)
        self.max_points = max_points

    @property
    def noise_var(self) -> torch.Tensor:
        """``sigma_n^2`` = softplus(raw) + floor^2."""
        return F.softplus(self.raw_noise) + self.noise_floor**2

    @property
    def fill_prior(self) -> nn.Module | None:
        """The densifier whose output is this GP's mean (``mean='fill'``), else None."""
        return self.prior if self.mean == "fill" else None

    @property
    def predictive_noise_var(self) -> torch.Tensor | float:
        """What to add to the returned variance for a measurement's predictive variance: ``sigma_n^2``
        (times the calibration), or 0 in log-depth mode, whose variance already includes it."""
        return 0.0 if self.log_depth else self.noise_var * self.variance_scale

    def _gather(self, grey: torch.Tensor, sparse: torch.Tensor):
        """Patches in the GP's space (depth or log-depth) and the prior mean at the training points
        (P, N) and the patch pixels (P, n * n)."""
        obs = sparse > 0
        val = torch.where(obs, sparse.clamp_min(1e-6).log(), torch.zeros_like(sparse)) if self.log_depth else sparse
        n, c = self.patch_size, self.context
        pb = gather_patches(grey, val, n, c, self.max_points, observed=obs if self.log_depth else None)
        if self.mean != "fill":
            mt, mq = window_means(self.mean, pb)
            return pb, mt, mq
        with torch.no_grad():
            fill, _ = self.prior(grey, sparse)
        fill = fill.to(sparse.dtype)
        if self.log_depth:  # a fill never below the nearest data's scale (log of <= 0 is undefined)
            floor = sparse[obs].min() * 0.5 if obs.any() else torch.tensor(0.1, dtype=sparse.dtype)
            fill = torch.log(fill.clamp_min(float(floor)))
        return pb, values_at_training_points(fill, pb), tile(fill, n)

    def _cross(self, x: torch.Tensor, qg: torch.Tensor, real: torch.Tensor) -> torch.Tensor:
        """K(X, X*) with padding rows zeroed."""
        n = self.patch_size
        if self.kernel.kind == "rbf":
            return grid_cross_covariance(self.kernel, x, qg, n, real)
        q = torch.arange(n, dtype=x.dtype, device=x.device)
        xq = torch.stack((q[:, None].expand(n, n).reshape(-1), q[None, :].expand(n, n).reshape(-1)), -1)
        xq = torch.cat((xq.expand(x.shape[0], -1, -1), qg[..., None]), -1)
        return self.kernel(x, xq) * real[..., None].to(x.dtype)

    @half_in_float32
    def densify(self, grey: torch.Tensor, sparse_depth: torch.Tensor) -> DensifyOutput:
        """Dense depth, variance, prior flags and rescue counts for (B, 1, H, W) inputs.

        NaN/inf depths count as missing; negative depths and non-finite grey raise ``ValueError``.
        Kernel values below the smallest normal float are set to zero (see :func:`exp_no_subnormal_`).
        """
        check_inputs(grey, sparse_depth)
        sparse_depth = clean_sparse(sparse_depth).to(grey.dtype)
        pb, mt, mq = self._gather(grey, sparse_depth)
        P = pb.lengths.shape[0]
        nn2 = self.patch_size**2
        dt, dev = grey.dtype, grey.device
        mu = mq.clone()
        sv = self.kernel.outputscale.to(dt)
        var = sv.expand(P, nn2).clone()
        nv = self.noise_var.to(dt)
        stats = SolveStats()
        has = pb.lengths > 0
        order = torch.argsort(pb.lengths, stable=True)
        order = order[has[order]]
        # one gather into size order; the chunks below are then contiguous slices (views)
        lens_s = pb.lengths[order]
        x_s, r_s = pb.x_train[order], pb.y_train[order] - mt[order]
        qg_s, mq_s = pb.query_grey[order], mq[order]
        mu_s = torch.empty_like(mq_s)
        var_s = torch.empty_like(mq_s)

        def solve_chunk(span: tuple[int, int]) -> SolveStats:
            start, stop = span
            nmax = int(lens_s[stop - 1])  # sorted ascending: the last is the largest
            x = x_s[start:stop, :nmax]
            real = torch.arange(nmax, device=dev)[None] < lens_s[start:stop, None]
            Kxx = self.kernel(x, x)
            r = r_s[start:stop, :nmax]
            noise = nv
            if self.noise_model == "student_t" and self.irls_iters:
                noise = student_t_noise(Kxx, r, real, nv, self.nu, self.irls_iters, sv.detach())
            alpha, Linv, st = factor_systems(Kxx, r, real, noise, sv.detach())
            # the (P, N, n*n) cross-covariance is the largest tensor: built and consumed in blocks
            # that stay in the core's cache (the passes over it are memory-bound otherwise)
            step = max(1, CROSS_BLOCK // (nmax * nn2))
            for a in range(0, stop - start, step):
                b = min(a + step, stop - start)
                Kxq = self._cross(x[a:b], qg_s[start + a : start + b], real[a:b])
                dmu, v = posterior_from_factors(Kxq, alpha[a:b], Linv[a:b], sv)
                mu_s[start + a : start + b] = mq_s[start + a : start + b] + dmu
                if self.spread_variance > 0:
                    spread = local_spread(Kxq, r[a:b], real[a:b], dmu, SPREAD_PRIOR * sv.detach())
                    v = v + self.spread_variance * spread
                var_s[start + a : start + b] = v
            return st

        # cache-sized chunks, bucketed by size, each on one thread (side by side on a pool): the
        # result does not depend on the thread count (fusionnet.threads)
        # largest windows first: the pool's workers then finish together (each writes its own rows)
        spans = chunk_spans(lens_s.tolist(), self.chunk_size)[::-1]
        for st in map_deterministic(solve_chunk, spans, dev):
            stats += st
        mu[order] = mu_s
        var[order] = var_s
        if self.clamp_to_window and has.any() and self.mean != "fill":
            mu, var = clamp_to_window_range(mu, var, pb, has)
        elif self.clamp_to_window and has.any():
            mu, var = clamp_to_frame_range(mu, var, pb, has)
        prior = ~has
        if prior.any() and self.mean != "fill":  # the fill mean is dense: nothing to borrow
            if not has.any():
                warnings.warn(
                    "no LiDAR pixel in the frame: output is the prior (depth 0, variance sigma_f^2), "
                    "flagged in prior_mask",
                    stacklevel=2,
                )
            centre = mq.mean(1)
            filled = fill_from_neighbours(centre, has, pb.grid)
            mu[prior] = filled[prior][:, None].expand(-1, nn2)
        prior_img = patch_flags_image(prior, pb)
        depth, var_img = self._to_output(untile(mu, pb), untile(var, pb), prior_img, bool(prior.any()))
        return DensifyOutput(depth, var_img, prior_img, stats)

    def _to_output(self, depth, var_img, prior_img, any_prior: bool):
        """The calibrated (B, 1, H, W) depth and variance from the GP's space."""
        scale: torch.Tensor | float = self.variance_scale
        if self.mean == "fill" and any_prior and self.prior_variance_scale != self.variance_scale:
            scale = torch.where(prior_img, self.prior_variance_scale, self.variance_scale).to(depth.dtype)
        if self.log_depth:  # log-normal measurement: mean exp(m + s/2), variance (e^s - 1) e^(2m + s)
            s = (var_img + self.noise_var.to(depth.dtype)) * scale
            var_img = torch.expm1(s) * torch.exp(2 * depth + s)
            return (torch.exp(depth + 0.5 * s) if self.log_estimate == "mean" else torch.exp(depth)), var_img
        return depth, var_img * scale

    def forward(self, grey: torch.Tensor, sparse_depth: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(depth (B, 1, H, W), variance (B, 1, H, W))``; see :meth:`densify`."""
        out = self.densify(grey, sparse_depth)
        return out.depth, out.variance

    def log_marginal_likelihood(
        self,
        grey: torch.Tensor,
        sparse_depth: torch.Tensor,
        max_patches: int | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Summed log marginal likelihood of the LiDAR pixels of all (or ``max_patches`` random) patches."""
        check_inputs(grey, sparse_depth)
        pb, mt, _ = self._gather(grey, clean_sparse(sparse_depth).to(grey.dtype))
        keep = torch.nonzero(pb.lengths > 0).squeeze(1)
        if max_patches is not None and keep.numel() > max_patches:
            keep = keep[torch.randperm(keep.numel(), generator=generator, device=keep.device)[:max_patches]]
        nmax = int(pb.lengths[keep].max()) if keep.numel() else 0
        x, y, lens = pb.x_train[keep, :nmax], pb.y_train[keep, :nmax], pb.lengths[keep]
        return gp_log_marginal_likelihood(x, y - mt[keep, :nmax], lens, self.kernel, self.noise_var, None)

    def fit(
        self,
        grey: torch.Tensor,
        sparse_depth: torch.Tensor,
        iters: int = 150,
        lr: float = 0.05,
        max_patches: int | None = 1024,
        seed: int = 0,
        verbose: bool = False,
    ) -> list[float]:
        """Type-II maximum likelihood on the LiDAR pixels of (B, 1, H, W) frames; see :meth:`fit_points`."""
        check_inputs(grey, sparse_depth)
        pb, mt, _ = self._gather(grey.double(), clean_sparse(sparse_depth).double())
        keep = torch.nonzero(pb.lengths > 0).squeeze(1)
        g = torch.Generator(device=keep.device).manual_seed(seed)
        if max_patches is not None and keep.numel() > max_patches:
            keep = keep[torch.randperm(keep.numel(), generator=g, device=keep.device)[:max_patches]]
        if keep.numel() == 0:
            raise ValueError("cannot fit hyperparameters: no LiDAR pixel in the input")
        nmax = int(pb.lengths[keep].max())
        x, y = pb.x_train[keep, :nmax], pb.y_train[keep, :nmax] - mt[keep, :nmax]
        return self.fit_points(x, y, pb.lengths[keep], iters, lr, verbose)

    def fit_points(
        self,
        x: torch.Tensor,
        y: torch.Tensor,
        lengths: torch.Tensor,
        iters: int = 150,
        lr: float = 0.05,
        verbose: bool = False,
    ) -> list[float]:
        """Maximise the summed log marginal likelihood of padded patch data with Adam, in float64.

        Args:
            x: (P, N, 3) features ``(row, col, grey)``; y: (P, N) targets with the prior mean
                already removed; lengths: (P,).

        Returns:
            Negative LML per training point at each iteration.
        """
        x, y = x.double(), y.double()
        n_points = max(int(lengths.sum()), 1)
        orig = next(self.parameters()).dtype
        self.double()
        opt = torch.optim.Adam(self.parameters(), lr=lr)
        hist = []
        # gradients are accumulated over groups of patches of similar size, so that memory stays
        # bounded (about `budget` Gram-matrix entries alive at once) however dense the windows are
        order = torch.argsort(lengths, descending=True)
        groups, start, budget = [], 0, 2_000_000
        while start < order.numel():  # largest first: a group's first patch sets its padded size
            nmax = max(int(lengths[order[start]]), 1)
            size = max(1, budget // (nmax * nmax))
            groups.append((order[start : start + size], nmax))
            start += size
        try:
            for it in range(iters):
                opt.zero_grad()
                total = 0.0
                for idx, nmax in groups:  # groups of patches, each batched
                    loss = -gp_log_marginal_likelihood(
                        x[idx, :nmax], y[idx, :nmax], lengths[idx], self.kernel, self.noise_var, None
                    )
                    loss.backward()
                    total += loss.item()
                opt.step()
                hist.append(total / n_points)
                if verbose and it % 25 == 0:
                    print(
                        f"iter {it:4d}  -lml/point {hist[-1]:.4f}  {self.kernel.extra_repr()}  "
                        f"sigma_n={math.sqrt(self.noise_var.item()):.4f}"
                    )
        finally:
            self.to(orig)
        return hist
