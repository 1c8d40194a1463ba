"""Temporal accumulation of LiDAR sweeps into the current frame, with or without ego-motion
compensation (paper §4.4.1)."""

from __future__ import annotations

import numpy as np
import torch


def accumulate_sweeps(
    points: list[torch.Tensor], poses: list[np.ndarray], current: int, compensate: bool = True
) -> torch.Tensor:
    """Stack sweeps into the LiDAR frame of sweep ``current``.

    Args:
        points: per sweep (N_k, 3) in its own LiDAR frame.
        poses: per sweep 4x4 world-from-LiDAR.
        current: index of the reference sweep.
        compensate: apply ``T_current^-1 T_k`` (True) or stack the raw points as if the robot had
            not moved (False: static objects smear by the distance driven).

    Returns:
        (sum N_k, 3) points.
    """
    if len(points) != len(poses):
        raise ValueError(f"{len(points)} sweeps but {len(poses)} poses")
    out = []
    inv = np.linalg.inv(np.asarray(poses[current], dtype=np.float64))
    for p, T in zip(points, poses, strict=True):
        if compensate:
            m = torch.from_numpy(inv @ np.asarray(T, dtype=np.float64)).to(p)
            p = p @ m[:3, :3].T + m[:3, 3]
        out.append(p)
    return torch.cat(out) if out else torch.zeros(0, 3)


def spread(values: torch.Tensor, lo: float = 0.05, hi: float = 0.95) -> float:
    """Inter-percentile range (default 5 %-95 %) of a 1-D tensor, a robust extent."""
    if values.numel() < 2:
        return float("nan")
    q = torch.quantile(values.double(), torch.tensor([lo, hi], dtype=torch.float64))
    return float(q[1] - q[0])
