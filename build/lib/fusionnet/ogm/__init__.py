"""Occupancy grids: LiDAR grid, image grid, fusion ops, grid -> image mask, accumulation (SPEC §4)."""

from fusionnet.ogm.accumulate import accumulate_sweeps, spread
from fusionnet.ogm.fusion import (
    FusionResult,
    blind_spot_mask,
    conservative_fusion,
    state_log_odds,
    uncertainty_fusion,
)
from fusionnet.ogm.grid import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    GridSpec,
    floor_points,
    grid_to_mask,
    image_grid,
    image_log_odds,
    lidar_grid,
    trace_free,
    visibility_cut,
)

__all__ = [
    "FREE",
    "OCCUPIED",
    "UNKNOWN",
    "FusionResult",
    "GridSpec",
    "accumulate_sweeps",
    "blind_spot_mask",
    "conservative_fusion",
    "floor_points",
    "grid_to_mask",
    "image_grid",
    "image_log_odds",
    "lidar_grid",
    "spread",
    "state_log_odds",
    "trace_free",
    "uncertainty_fusion",
    "visibility_cut",
]
