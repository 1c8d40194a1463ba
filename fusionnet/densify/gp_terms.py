"""Pieces of the GP densifier kept apart from its module: the plane prior mean,
reading a dense image at every window's training pixels, and the local spread of a window's data
around the prediction (the ``calibration.spread`` term, :class:`~fusionnet.densify.gp_parts.VarianceFactors`)."""

from __future__ import annotations

import torch

from fusionnet.checks import check_number
from fusionnet.densify.patches import PatchBatch

SPREAD_PRIOR = 0.1
"""Kernel weight of a pseudo-observation at the prediction in the local spread (so one far point
does not make a pixel's spread its full squared residual)."""


def plane_fit(x: torch.Tensor, y: torch.Tensor, lengths: torch.Tensor, ridge: float = 1e-3) -> torch.Tensor:
    """Least-squares plane ``depth = a + b row + c col`` per patch, (P, 3); constant when N < 3."""
    P, N, _ = x.shape
    real = (torch.arange(N, device=x.device)[None] < lengths[:, None]).to(x.dtype)
    A = torch.cat((torch.ones_like(x[..., :1]), x[..., :2] / 16.0), -1) * real[..., None]
    AtA = A.transpose(1, 2) @ A + ridge * torch.eye(3, dtype=x.dtype, device=x.device)
    Aty = A.transpose(1, 2) @ (y * real).unsqueeze(-1)
    coef = torch.linalg.solve(AtA, Aty).squeeze(-1)
    const = (y * real).sum(1) / lengths.clamp_min(1).to(x.dtype)
    few = lengths < 3
    coef = torch.where(few[:, None], torch.stack((const, torch.zeros_like(const), torch.zeros_like(const)), 1), coef)
    return coef


def values_at_training_points(image: torch.Tensor, pb: PatchBatch) -> torch.Tensor:
    """(P, N) values of a (B, 1, H, W) image at every window's training pixels (0 in padding), from
    the pixels' positions relative to their patch (no second gather)."""
    B, H, W = pb.shape
    gh, gw = pb.grid
    n = pb.patch_size
    P, N = pb.y_train.shape
    p = torch.arange(P, device=image.device)
    b, i, j = p // (gh * gw), (p // gw) % gh, p % gw
    rows = (i[:, None] * n + pb.x_train[..., 0].round().long()).clamp(0, H - 1)
    cols = (j[:, None] * n + pb.x_train[..., 1].round().long()).clamp(0, W - 1)
    vals = image[:, 0][b[:, None].expand(P, N), rows, cols]
    real = torch.arange(N, device=image.device)[None] < pb.lengths[:, None]
    return torch.where(real, vals, torch.zeros((), dtype=vals.dtype, device=vals.device))


def local_spread(
    w: torch.Tensor, r: torch.Tensor, real: torch.Tensor, mu: torch.Tensor, prior: float | torch.Tensor = SPREAD_PRIOR
) -> torch.Tensor:
    """Kernel-weighted mean squared difference between a window's residual targets ``r`` (P, N) and
    the prediction ``mu`` (P, M) at every query pixel: ``sum_i w_iq (r_i - mu_q)^2 / (sum_i w_iq +
    prior)`` with weights ``w`` (P, N, M) (zero in padding rows), by one batched product and a sum. Pass the
    kernel itself as ``w`` and ``SPREAD_PRIOR * sigma_f^2`` as ``prior`` to weigh by the correlation
    without a scaled copy of the kernel."""
    rz = torch.where(real, r, torch.zeros((), dtype=r.dtype, device=r.device)).unsqueeze(1)
    a21 = torch.cat((rz * rz, rz), 1) @ w  # (P, 2, M): both weighted sums in one product
    a2, a1 = a21[:, :1], a21[:, 1:]
    a0 = w.sum(1, keepdim=True)
    m = mu.unsqueeze(1)
    return ((a2 - 2 * m * a1 + m.square() * a0) / (a0 + prior)).squeeze(1).clamp_min(0)


__all__ = ["SPREAD_PRIOR", "local_spread", "plane_fit", "values_at_training_points"]


# (low, high, integer, low excluded, may be None) of each numeric GPDensifier setting
GP_SETTINGS = {
    "patch_size": (2, 512, True, False, False),
    "context": (0, 512, True, False, True),
    "chunk_size": (1, None, True, False, False),
    "max_points": (1, None, True, False, True),
}


def check_gp_settings(**values) -> None:
    """Range, type and finiteness of the numeric GP settings (:data:`GP_SETTINGS`); the error names
    the setting."""
    for name, value in values.items():
        low, high, integer, above, optional = GP_SETTINGS[name]
        check_number(name, value, low=low, high=high, integer=integer, above=above, optional=optional)
