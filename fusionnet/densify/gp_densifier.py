"""The batched exact-GP densifier (SPEC §3): sparse LiDAR depth + grey image -> dense depth and variance."""

from __future__ import annotations

import math

import torch
from torch import nn

from fusionnet.densify.contract import Densified, noise_variance
from fusionnet.densify.exact_gp import SolveStats, factor_systems, gp_log_marginal_likelihood, posterior_from_factors
from fusionnet.densify.gp_parts import ConstantMean, GaussianLikelihood, PriorMean, VarianceFactors
from fusionnet.densify.gp_terms import SPREAD_PRIOR, check_gp_settings, local_spread
from fusionnet.densify.kernels import Kernel, SpatialGreyKernel
from fusionnet.densify.patches import (
    check_inputs,
    chunk_spans,
    clean_sparse,
    gather_patches,
    half_in_float32,
    patch_flags_image,
    untile,
)
from fusionnet.threads import map_deterministic

CROSS_BLOCK = 1 << 18  # kernel entries per block of the cross-covariance (1 MiB in float32)


class GPDensifier(nn.Module):
    """Patch-wise exact GP resolution matching (the paper's method, SPEC §3), composed of a kernel,
    a prior mean, a likelihood and the factors on its predictive variance (:mod:`fusionnet.densify.gp_parts`).

    Args:
        kernel: a :class:`~fusionnet.densify.kernels.Kernel` (default: the paper's spatial x grey
            kernel, :class:`~fusionnet.densify.kernels.SpatialGreyKernel`).
        mean: a :class:`~fusionnet.densify.gp_parts.PriorMean`: ``ConstantMean()`` (the window's data
            mean, the paper's, default), ``ZeroMean()``, ``PlaneMean()``; a dense fill by another
            densifier is ``FillMean(prior)``.
        likelihood: the observation noise: :class:`~fusionnet.densify.gp_parts.GaussianLikelihood`
            (default ``sigma_n`` 0.06 m, floor 0.03 m) or ``StudentTLikelihood``.
        variance_factors: :class:`~fusionnet.densify.gp_parts.VarianceFactors` (default: factor 1,
            no spread term), fitted on an input-ring hold-out by ``fusionnet-fit``.
        patch_size: n (default 16).
        context: pixels of context on each side (default n // 2).
        chunk_size: patches solved together (bounds memory; bucketed by their number of points).
        max_points: optional cap on training points per window (nearest the patch centre).
        log_depth: ``False`` (default): model depth; ``True`` or ``"median"``: model log-depth (depths
            positive by construction) and output the log-normal measurement's median ``exp(m)``
            (never inflated far from data); ``"mean"``: its mean ``exp(m + s/2)``. The variance is
            then ``(e^s - 1) e^(2m + s)`` (which includes the noise: :attr:`predictive_noise_var` is 0).
        clamp_to_window: keep each patch's mean within its window's data range (the clamped amount
            added to the variance); with a dense mean, within the frame's data range.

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
        kernel: Kernel | None = None,
        mean: PriorMean | None = None,
        likelihood: GaussianLikelihood | None = None,
        variance_factors: VarianceFactors | None = None,
        patch_size: int = 16,
        context: int | None = None,
        chunk_size: int = 128,
        max_points: int | None = None,
        log_depth: bool | str = False,
        clamp_to_window: bool = True,
        **moved,
    ):
        super().__init__()
        if moved:
            new = {"log_estimate": "log_depth ('median' or 'mean')", "calibration": "variance_factors"}
            raise TypeError("; ".join(f"GPDensifier's {k} is {new[k]} now" if k in new else
                                      f"GPDensifier got an unknown setting {k!r}" for k in sorted(moved)))  # fmt: skip
        check_gp_settings(patch_size=patch_size, context=context, chunk_size=chunk_size, max_points=max_points)
        kernel = SpatialGreyKernel() if kernel is None else kernel
        mean = ConstantMean() if mean is None else mean
        for name, obj, kind in (("kernel", kernel, Kernel), ("mean", mean, PriorMean)):
            if not isinstance(obj, kind):
                raise TypeError(
                    f"{name} must be a {kind.__name__} (fusionnet.densify; a config names its class with "
                    f"_target_), got {obj!r:.60}"
                )
        likelihood = GaussianLikelihood() if likelihood is None else likelihood
        variance_factors = VarianceFactors() if variance_factors is None else variance_factors
        for name, part, cls in (("likelihood", likelihood, GaussianLikelihood),
                                ("variance_factors", variance_factors, VarianceFactors)):  # fmt: skip
            if not isinstance(part, cls):
                raise TypeError(f"{name} must be a {cls.__name__} (or a subclass), got {type(part).__name__}")
        if not (isinstance(log_depth, bool) or log_depth in ("median", "mean")):
            raise ValueError(f"log_depth must be false, true (= 'median') or 'mean', got {log_depth!r}")
        self.kernel: Kernel = kernel
        self.mean: PriorMean = mean
        self.likelihood: GaussianLikelihood = likelihood
        self.variance_factors: VarianceFactors = variance_factors
        self.patch_size = int(patch_size)
        self.context = self.patch_size // 2 if context is None else int(context)
        self.chunk_size = int(chunk_size)
        self.max_points = max_points
        self.log_depth = log_depth is not False  # True, "median" or "mean" (checked above)
        self.log_estimate = "mean" if log_depth == "mean" else "median"
        self.clamp_to_window = bool(clamp_to_window)

    @property
    def noise_var(self) -> torch.Tensor:
        """``sigma_n^2`` of the likelihood."""
        return self.likelihood.noise_var

    @property
    def fill_prior(self) -> nn.Module | None:
        """The densifier whose output is this GP's mean (a :class:`FillMean`), else None."""
        return getattr(self.mean, "prior", None) if self.mean.dense else None

    @property
    def predictive_noise_var(self) -> torch.Tensor | float:
        """What to add to the returned variance for a measurement's predictive variance: ``sigma_n^2``
        (times the variance factors' scale), or 0 in log-depth mode, whose variance already includes it."""
        return 0.0 if self.log_depth else self.noise_var * self.variance_factors.scale

    def _gather(self, grey: torch.Tensor, sparse: torch.Tensor):
        """Patches in the GP's space (depth or log-depth) and the prior mean at the training points
        (P, N) and the patch pixels (P, n * n)."""
        obs = sparse > 0
        val = torch.where(obs, sparse.clamp_min(1e-6).log(), torch.zeros_like(sparse)) if self.log_depth else sparse
        pb = gather_patches(grey, val, self.patch_size, self.context, self.max_points,
                            observed=obs if self.log_depth else None)  # fmt: skip
        mt, mq = self.mean(pb, grey, sparse, self.log_depth)
        return pb, mt, mq

    @half_in_float32
    def densify(self, grey: torch.Tensor, sparse_depth: torch.Tensor) -> Densified:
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
        cal = self.variance_factors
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
            noise = self.likelihood.window_noise(Kxx, r, real, sv.detach())
            alpha, Linv, st = factor_systems(Kxx, r, real, noise, sv.detach())
            # the (P, N, n*n) cross-covariance is the largest tensor: built and consumed in blocks
            # that stay in the core's cache (the passes over it are memory-bound otherwise)
            step = max(1, CROSS_BLOCK // (nmax * nn2))
            for a in range(0, stop - start, step):
                b = min(a + step, stop - start)
                Kxq = self.kernel.cross_on_grid(x[a:b], qg_s[start + a : start + b], self.patch_size, real[a:b])
                dmu, v = posterior_from_factors(Kxq, alpha[a:b], Linv[a:b], sv)
                mu_s[start + a : start + b] = mq_s[start + a : start + b] + dmu
                if cal.spread > 0:
                    spread = local_spread(Kxq, r[a:b], real[a:b], dmu, SPREAD_PRIOR * sv.detach())
                    v = v + cal.spread * spread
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
        if self.clamp_to_window and has.any():
            mu, var = self.mean.clamp(mu, var, pb, has)
        prior = ~has
        mu = self.mean.empty_windows(mu, mq, has, pb)
        prior_img = patch_flags_image(prior, pb)
        depth, var_img = self._to_output(untile(mu, pb), untile(var, pb), prior_img, bool(prior.any()))
        return Densified(depth, var_img, noise_variance(self), prior_img, stats=stats)

    def _to_output(self, depth, var_img, prior_img, any_prior: bool):
        """The calibrated (B, 1, H, W) depth and variance from the GP's space."""
        scale = self.variance_factors.factor(prior_img, self.mean.dense, any_prior)
        if isinstance(scale, torch.Tensor):
            scale = scale.to(depth.dtype)
        if self.log_depth:  # log-normal measurement: mean exp(m + s/2), variance (e^s - 1) e^(2m + s)
            s = (var_img + self.noise_var.to(depth.dtype)) * scale
            var_img = torch.expm1(s) * torch.exp(2 * depth + s)
            return (torch.exp(depth + 0.5 * s) if self.log_estimate == "mean" else torch.exp(depth)), var_img
        return depth, var_img * scale

    def forward(self, grey: torch.Tensor, sparse_depth: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(depth (B, 1, H, W), variance (B, 1, H, W))``; see :meth:`densify`."""
        out = self.densify(grey, sparse_depth)
        return out.depth, out.variance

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


def gp_fill(grey: torch.Tensor, sparse_depth: torch.Tensor, **settings) -> Densified:
    """The functional form: :class:`GPDensifier` (``settings`` are its arguments) applied without
    gradients to (B, 1, H, W) inputs.

    Example:
        >>> from fusionnet.densify import PlaneMean, StudentTLikelihood
        >>> grey = torch.rand(1, 1, 32, 32); sparse = torch.zeros(1, 1, 32, 32); sparse[..., ::4, ::4] = 3.0
        >>> out = gp_fill(grey, sparse, mean=PlaneMean(), likelihood=StudentTLikelihood(noise_std=0.1))
        >>> bool((out.depth - 3).abs().max() < 1e-3), bool((out.variance > 0).all())
        (True, True)
    """
    with torch.no_grad():
        return GPDensifier(**settings).densify(grey, sparse_depth)
