"""Evaluation tasks, chosen by the data config's ``task._target_``: each is built with its settings
and has ``run(parts, out_dir, log)`` (:class:`fusionnet.eval.parts.EvalParts`). The real-data
hold-out is :class:`fusionnet.eval.holdout.HoldoutEvaluation` (its own package, which uses this
one's helpers)."""

from fusionnet.eval.tasks.road import RoadTransferEvaluation, max_f, read_road_mask
from fusionnet.eval.tasks.scenarios import ScenarioEvaluation

__all__ = ["RoadTransferEvaluation", "ScenarioEvaluation", "max_f", "read_road_mask"]
