"""Free-space detection: rules from depth, the HOG + SVM image baseline, the learned head (SPEC §4).

The learned head (:mod:`fusionnet.fsd.head`) is imported when first named: it needs Lightning
(~3 s to import), which the live path (``fusionnet.Pipeline``) does not."""

import importlib
from typing import TYPE_CHECKING

from fusionnet.fsd.depth_rules import free_from_depth, free_probability, height_above_floor, up_component
from fusionnet.fsd.svm import HOGSVMDetector, patch_labels

if TYPE_CHECKING:
    from fusionnet.fsd.head import INPUTS, FSDHead, FSDModule, head_inputs

_HEAD = ("INPUTS", "FSDHead", "FSDModule", "head_inputs")


def __getattr__(name: str):
    if name in _HEAD:
        return getattr(importlib.import_module("fusionnet.fsd.head"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "INPUTS",
    "FSDHead",
    "FSDModule",
    "HOGSVMDetector",
    "free_from_depth",
    "free_probability",
    "head_inputs",
    "height_above_floor",
    "patch_labels",
    "up_component",
]
