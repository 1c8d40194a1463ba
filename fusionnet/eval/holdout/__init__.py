"""Densification scored on real LiDAR without dense ground truth, in one place: the beam hold-out
protocols and their scoring (:mod:`~fusionnet.eval.holdout.task`), intervals calibrated on frames
or sectors the row does not score (:mod:`~fusionnet.eval.holdout.intervals`), the input-ring splits
and scales that fit and calibrate a GP for a sensor without reading the scored rings
(:mod:`~fusionnet.eval.holdout.inner`, used by ``fusionnet-fit``). The splits themselves are
in :mod:`fusionnet.data.holdout`, the Student-t interval fits in :mod:`fusionnet.metrics.intervals`."""

from fusionnet.eval.holdout.task import HoldoutEvaluation, IntervalSettings, evaluate_holdout

__all__ = ["HoldoutEvaluation", "IntervalSettings", "evaluate_holdout"]
