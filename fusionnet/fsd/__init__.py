"""Free-space detection: rules from depth, the HOG + SVM image baseline, the learned head (SPEC §4).

The learned head (:mod:`fusionnet.fsd.head`) is imported when first named: it needs Lightning
(~3 s to import), which the live path (``fusionnet.Pipeline``) does not."""

from typing import TYPE_CHECKING

from fusionnet.fsd.depth_rules import free_from_depth, free_probability, height_above_floor, up_component
from fusionnet.fsd.svm import HOGSVMDetector, patch_labels
from fusionnet.lazy import lazy_names

if TYPE_CHECKING:
    from fusionnet.fsd.head import INPUTS, FSDHead, FSDModule, head_inputs

__getattr__ = lazy_names(
    __name__, dict.fromkeys(("INPUTS", "FSDHead", "FSDModule", "head_inputs"), "fusionnet.fsd.head")
)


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
