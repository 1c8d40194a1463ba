"""Evaluation as a composition of parts: a task (``data.task``), free-space methods
(``configs/method/``), densifiers (``configs/densifier/``), regions, confusion counts and one table
writer; run from the configuration by :func:`fusionnet.cli.evaluate.evaluate`."""

from fusionnet.eval.context import Densified, FrameContext, densify
from fusionnet.eval.methods import (
    ConservativeFusion,
    FreeFromDepth,
    FreeFromDepthUncertain,
    FreeSpaceMethod,
    ImageDetector,
    LearnedHeads,
    LidarGridMethod,
    UncertaintyFusion,
)
from fusionnet.eval.regions import REGIONS, region_masks
from fusionnet.eval.scoring import ConfusionTable, scores_from_counts
from fusionnet.eval.tables import markdown_table

__all__ = [
    "ConfusionTable",
    "ConservativeFusion",
    "Densified",
    "FrameContext",
    "FreeFromDepth",
    "FreeFromDepthUncertain",
    "FreeSpaceMethod",
    "ImageDetector",
    "LearnedHeads",
    "LidarGridMethod",
    "UncertaintyFusion",
    "densify",
    "REGIONS",
    "markdown_table",
    "region_masks",
    "scores_from_counts",
]
