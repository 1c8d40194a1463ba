"""Metrics: depth errors and uncertainty calibration (SPEC §4)."""

from fusionnet.metrics.depth import (
    ause,
    coverage,
    depth_errors,
    gaussian_nll,
    sparsification_curve,
    uncertainty_metrics,
)
from fusionnet.metrics.intervals import StudentTIntervals, leave_one_frame_out, leave_one_out_intervals
from fusionnet.metrics.masks import mask_metrics, scores_from_counts

__all__ = [
    "StudentTIntervals",
    "leave_one_frame_out",
    "leave_one_out_intervals",
    "mask_metrics",
    "scores_from_counts",
    "ause",
    "coverage",
    "depth_errors",
    "gaussian_nll",
    "sparsification_curve",
    "uncertainty_metrics",
]
