"""The GP densifier's parts besides its kernel, each an object with its own settings, built from a
``_target_`` config (``configs/densifier/mean/``, ``likelihood/``) as gpytorch composes a model:

* prior means: :class:`ZeroMean`, :class:`ConstantMean` (the paper's window mean),
  :class:`PlaneMean`, :class:`FillMean` (a dense fill by another densifier; the GP models its residual);
* likelihoods (observation noise): :class:`GaussianLikelihood` (the paper's),
  :class:`StudentTLikelihood` (heavy-tailed, by reweighting);
* :class:`VarianceFactors`: the factors on the predictive variance fitted on a hold-out.

A new mean overrides :meth:`PriorMean.forward` (and, for a dense one, sets ``dense``); a new
likelihood overrides :meth:`GaussianLikelihood.window_noise`.
"""

from __future__ import annotations

import warnings

import torch
import torch.nn.functional as F
from torch import nn

from fusionnet.checks import check_number
from fusionnet.densify.contract import checked_output
from fusionnet.densify.exact_gp import student_t_noise
from fusionnet.densify.gp_terms import plane_fit, values_at_training_points
from fusionnet.densify.kernels import inv_softplus
from fusionnet.densify.patches import (
    PatchBatch,
    clamp_to_frame_range,
    clamp_to_window_range,
    fill_from_neighbours,
    tile,
)


class PriorMean(nn.Module):
    """The GP's prior mean of every window.

    ``dense`` means: known at every pixel (a fill); the posterior mean is then clamped to the frame's
    data range instead of each window's, windows without data keep the mean instead of borrowing
    their neighbours', and those windows get their own variance factor
    (:attr:`VarianceFactors.prior_scale`).
    """

    dense = False

    def forward(
        self, pb: PatchBatch, grey: torch.Tensor, sparse: torch.Tensor, log_depth: bool
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The mean at the training points (P, N) and at the patch pixels (P, n * n), in the GP's
        space (log-depth when ``log_depth``); ``grey`` and ``sparse`` (B, 1, H, W) are the inputs."""
        raise NotImplementedError

    def clamp(self, mu: torch.Tensor, var: torch.Tensor, pb: PatchBatch, has: torch.Tensor):
        """Keep each window's posterior mean within its data's range (the clamped amount added to
        the variance); a dense mean clamps to the frame's range."""
        if self.dense:
            return clamp_to_frame_range(mu, var, pb, has)
        return clamp_to_window_range(mu, var, pb, has)

    def empty_windows(self, mu: torch.Tensor, mq: torch.Tensor, has: torch.Tensor, pb: PatchBatch) -> torch.Tensor:
        """The mean of windows without data (``~has``): their neighbours' window mean (a dense mean
        is known there and stays)."""
        prior = ~has
        if self.dense or not prior.any():
            return mu
        if not has.any():
            warnings.warn(
                "no LiDAR pixel in the frame: output is the prior (depth 0, variance sigma_f^2), flagged in prior_mask",
                stacklevel=3,
            )
        filled = fill_from_neighbours(mq.mean(1), has, pb.grid)
        mu[prior] = filled[prior][:, None].expand(-1, mu.shape[1])
        return mu


class ZeroMean(PriorMean):
    """Zero prior mean."""

    def forward(self, pb, grey, sparse, log_depth):
        P, n = pb.y_train.shape[0], pb.patch_size
        return torch.zeros_like(pb.y_train), pb.y_train.new_zeros(P, n * n)


class ConstantMean(PriorMean):
    """Each window's data mean (the paper's)."""

    def forward(self, pb, grey, sparse, log_depth):
        y = pb.y_train
        P, N = y.shape
        m = y.sum(1) / pb.lengths.clamp_min(1).to(y.dtype)
        return m[:, None].expand(P, N), m[:, None].expand(P, pb.patch_size**2)


class PlaneMean(PriorMean):
    """A least-squares plane ``a + b row + c col`` through each window's data (rows and columns in
    units of 16 pixels; a constant for fewer than 3 points)."""

    def forward(self, pb, grey, sparse, log_depth):
        x, y, n = pb.x_train, pb.y_train, pb.patch_size
        coef = plane_fit(x, y, pb.lengths)
        q = torch.arange(n, dtype=y.dtype, device=y.device) / 16.0
        qr, qc = q[:, None].expand(n, n).reshape(-1), q[None, :].expand(n, n).reshape(-1)
        mt = coef[:, :1] + coef[:, 1:2] * x[..., 0] / 16.0 + coef[:, 2:3] * x[..., 1] / 16.0
        return mt, coef[:, :1] + coef[:, 1:2] * qr + coef[:, 2:3] * qc


class FillMean(PriorMean):
    """The dense fill of another densifier (e.g. :class:`~fusionnet.densify.DCTDensifier`): the GP
    models the fill's residual, and far from data returns the fill (no patch seams).

    Args:
        prior: a densifier, ``prior(grey, sparse) -> (depth, variance)``.
    """

    dense = True

    def __init__(self, prior: nn.Module):
        super().__init__()
        if not callable(prior):
            raise TypeError(f"FillMean needs a densifier as prior, got {type(prior).__name__}")
        self.prior = prior

    def forward(self, pb, grey, sparse, log_depth):
        with torch.no_grad():  # a fill of the wrong shape or with NaN: one error naming the prior
            fill, _ = checked_output(self.prior, self.prior(grey, sparse), sparse)
        fill = fill.to(sparse.dtype)
        if log_depth:  # a fill never below the nearest data's scale (log of <= 0 is undefined)
            obs = sparse > 0
            floor = sparse[obs].min() * 0.5 if obs.any() else torch.tensor(0.1, dtype=sparse.dtype)
            fill = torch.log(fill.clamp_min(float(floor)))
        return values_at_training_points(fill, pb), tile(fill, pb.patch_size)


class GaussianLikelihood(nn.Module):
    """Gaussian observation noise ``sigma_n^2`` = softplus(raw) + floor^2 (fitted by type-II ML).

    Args:
        noise_std: initial ``sigma_n`` (m; log units in log-depth).
        noise_floor: lower bound of ``sigma_n``: at least the sensor's range noise.
    """

    def __init__(self, noise_std: float = 0.06, noise_floor: float = 0.03):
        super().__init__()
        check_number("noise_std", noise_std, low=0, high=1e3, above=True)
        check_number("noise_floor", noise_floor, low=0, high=1e3, above=True)
        if noise_std < noise_floor:
            raise ValueError(f"noise_std {noise_std} is below noise_floor {noise_floor}")
        self.noise_floor = float(noise_floor)
        self.raw_noise = nn.Parameter(torch.tensor(inv_softplus(max(noise_std**2 - noise_floor**2, 1e-8))))

    @property
    def noise_var(self) -> torch.Tensor:
        return F.softplus(self.raw_noise) + self.noise_floor**2

    def window_noise(self, K: torch.Tensor, r: torch.Tensor, real: torch.Tensor, signal_var) -> torch.Tensor:
        """The noise variance of each window's points in the solve (a scalar here; per point for a
        robust likelihood), given the Gram matrices ``K`` (P, N, N), residual targets ``r`` (P, N)
        and the padding mask ``real``."""
        return self.noise_var.to(K.dtype)


class StudentTLikelihood(GaussianLikelihood):
    """Student-t observation noise with ``nu`` degrees of freedom, by ``irls_iters`` reweighting steps
    on leave-one-out residuals (:func:`~fusionnet.densify.exact_gp.student_t_noise`): a return through a
    gap or a mixed pixel no longer drags its window. Type-II ML stays Gaussian."""

    def __init__(self, noise_std: float = 0.3, noise_floor: float = 0.03, nu: float = 4.0, irls_iters: int = 2):
        super().__init__(noise_std, noise_floor)
        check_number("nu", nu, low=0, high=1e6, above=True)
        check_number("irls_iters", irls_iters, low=0, high=100, integer=True)
        self.nu, self.irls_iters = float(nu), int(irls_iters)

    def window_noise(self, K, r, real, signal_var):
        nv = super().window_noise(K, r, real, signal_var)
        if not self.irls_iters:
            return nv
        return student_t_noise(K, r, real, nv, self.nu, self.irls_iters, signal_var)


class VarianceFactors(nn.Module):
    """Factors on the GP's predictive variance, fitted on an input-ring hold-out (``fusionnet-fit``).

    Args:
        scale: factor on the variance (in log space with ``log_depth``).
        spread: adds this times the local spread of the window's data around the prediction
            (large where a window straddles two surfaces, where real errors are large).
        prior_scale: with a dense mean, the factor of windows without data (whose variance stands
            for the fill's own error); None: ``scale``.
    """

    def __init__(self, scale: float = 1.0, spread: float = 0.0, prior_scale: float | None = None):
        super().__init__()
        check_number("scale", scale, low=0, high=1e6, above=True)
        check_number("spread", spread, low=0, high=1e6)
        check_number("prior_scale", prior_scale, low=0, high=1e6, above=True, optional=True)
        self.scale, self.spread = float(scale), float(spread)
        self.prior_scale = None if prior_scale is None else float(prior_scale)

    def factor(self, prior_img: torch.Tensor, dense: bool, any_prior: bool) -> torch.Tensor | float:
        """The factor per pixel: ``prior_scale`` in the windows without data (``prior_img``, any of
        them: ``any_prior``) of a dense mean, ``scale`` elsewhere."""
        if not (dense and any_prior) or self.prior_scale is None or self.prior_scale == self.scale:
            return self.scale
        return torch.where(prior_img, self.prior_scale, self.scale)

    def extra_repr(self) -> str:
        return f"scale={self.scale:.6g}, spread={self.spread:.6g}, prior_scale={self.prior_scale}"


__all__ = [
    "ConstantMean",
    "FillMean",
    "GaussianLikelihood",
    "PlaneMean",
    "PriorMean",
    "StudentTLikelihood",
    "VarianceFactors",
    "ZeroMean",
]
