"""Free-space detection: rules from depth, the HOG + SVM image baseline, the learned head (SPEC §4)."""

from fusionnet.fsd.depth_rules import free_from_depth, free_probability, height_above_floor, up_component
from fusionnet.fsd.head import INPUTS, FSDHead, FSDModule, head_inputs
from fusionnet.fsd.svm import HOGSVMDetector, patch_labels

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
