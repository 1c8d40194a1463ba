"""Evaluation tasks, chosen by the data config's ``task._target_``: each is built with its settings
and has ``run(parts, out_dir, log)`` (:class:`fusionnet.eval.parts.EvalParts`)."""

from fusionnet.eval.holdout.task import HoldoutEvaluation, evaluate_holdout
from fusionnet.eval.tasks.road import RoadTransferEvaluation, max_f, read_road_mask
from fusionnet.eval.tasks.scenarios import ScenarioEvaluation

__all__ = [
    "HoldoutEvaluation",
    "RoadTransferEvaluation",
    "ScenarioEvaluation",
    "evaluate_holdout",
    "max_f",
    "read_road_mask",
]
