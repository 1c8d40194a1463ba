"""Grid fusion as tensor ops (SPEC §4 items 5-6).

* :func:`conservative_fusion`: overlay of the LiDAR and image grids, occupied wins, and the
  nearest obstacle on each ray from the robot hides what lies behind it.
* :func:`uncertainty_fusion` (the paper's proposal): each source votes in log-odds, weighted by
  a per-cell confidence:

  - LiDAR free evidence is trusted (``c = 1``) only where its lowest beam reaches the floor
    (horizontal range >= the blind-spot range ``H_L / tan 15 deg``); inside the blind spot it
    cannot see low obstacles, so its "free" counts for nothing (``c = 0``). LiDAR occupied
    evidence is trusted everywhere (its beams cover that height band at that range).
  - Image evidence is trusted (``c = 1``) in the LiDAR blind spot and wherever the LiDAR saw
    nothing; elsewhere it is down-weighted (``image_weight``, default 0.3) because the image
    detector confuses texture with obstacles and misses airborne objects.

  The confidences are returned so they can be inspected and plotted. Unlike the conservative
  overlay, no visibility cut is applied: each cell is decided by its own weighted evidence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from fusionnet.ogm.grid import FREE, OCCUPIED, UNKNOWN, GridSpec, visibility_cut

P_FREE, P_OCC = 0.2, 0.9


def logit(p: float) -> float:
    return math.log(p / (1 - p))


def state_log_odds(state: torch.Tensor, p_free: float = P_FREE, p_occ: float = P_OCC) -> torch.Tensor:
    """Log-odds of occupancy per cell: ``logit(p_occ)`` occupied, ``logit(p_free)`` free, 0 unknown."""
    out = torch.zeros(state.shape, dtype=torch.float32, device=state.device)
    out[state == FREE] = logit(p_free)
    out[state == OCCUPIED] = logit(p_occ)
    return out


def conservative_fusion(lidar: torch.Tensor, image: torch.Tensor, spec: GridSpec | None = None) -> torch.Tensor:
    """Occupied if either grid says so; free if either says free and none occupied; then the nearest
    obstacle on each ray from the robot wins (cells behind it unknown)."""
    spec = spec or GridSpec()
    out = torch.zeros_like(lidar)
    out[(lidar == FREE) | (image == FREE)] = FREE
    out[(lidar == OCCUPIED) | (image == OCCUPIED)] = OCCUPIED
    return visibility_cut(out, spec)


@dataclass
class FusionResult:
    """Fused states (X, Y) int8, the fused log-odds and the per-cell confidences of both sources."""

    state: torch.Tensor
    log_odds: torch.Tensor
    lidar_confidence: torch.Tensor
    image_confidence: torch.Tensor


def blind_spot_mask(spec: GridSpec, blind_range: float, device=None) -> torch.Tensor:
    """Cells nearer (horizontally) than ``blind_range`` to the LiDAR."""
    return torch.linalg.vector_norm(spec.centres(device=device), dim=-1) < blind_range


def uncertainty_fusion(
    lidar: torch.Tensor,
    image: torch.Tensor,
    blind_range: float,
    spec: GridSpec | None = None,
    image_weight: float = 0.3,
) -> FusionResult:
    """The paper's uncertainty-aware fusion (see module doc).

    Args:
        lidar: (X, Y) LiDAR grid states.
        image: (X, Y) image grid states (int8), or per-cell image log-odds (float, e.g. from
            :func:`fusionnet.ogm.grid.image_log_odds` with the SVM's calibrated probabilities).
        blind_range: e.g. ``fusionnet.geometry.VLP16.blind_spot_range()`` (2.28 m, the paper's rig).
        image_weight: image confidence outside the blind spot where the LiDAR saw something.
    """
    spec = spec or GridSpec()
    if lidar.shape != image.shape:
        raise ValueError(f"grids differ in shape: {tuple(lidar.shape)} vs {tuple(image.shape)}")
    blind = blind_spot_mask(spec, blind_range, lidar.device)
    c_l = torch.ones(lidar.shape, dtype=torch.float32, device=lidar.device)
    c_l[(lidar == FREE) & blind] = 0.0
    c_i = torch.full(lidar.shape, image_weight, dtype=torch.float32, device=lidar.device)
    c_i[blind | (lidar == UNKNOWN)] = 1.0
    l_img = image.float() if image.is_floating_point() else state_log_odds(image)
    lo = c_l * state_log_odds(lidar) + c_i * l_img
    state = torch.zeros_like(lidar)
    state[lo < -1e-6] = FREE
    state[lo > 1e-6] = OCCUPIED
    # no visibility cut: each cell is decided by its own weighted evidence (an image "obstacle" is
    # assumed at floor level and hides nothing from the LiDAR)
    return FusionResult(state, lo, c_l, c_i)
