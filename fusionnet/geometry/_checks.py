"""Small shared input checks with messages that name the problem."""

from __future__ import annotations

import torch


def check_points(points: torch.Tensor, name: str = "points") -> None:
    """Raise ``ValueError`` unless ``points`` is a floating tensor of shape (..., 3)."""
    if not isinstance(points, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(points).__name__}")
    if points.ndim < 1 or points.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (..., 3), got {tuple(points.shape)}")
    if not points.is_floating_point():
        raise ValueError(f"{name} must be a floating tensor, got {points.dtype}")
