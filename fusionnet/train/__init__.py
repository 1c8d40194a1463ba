"""Training the image-side detectors: the HOG + SVM baseline and the learned free-space heads
(Lightning, on the scenario DataModule), and the cache that lets the evaluation load them instead
of training inline."""

from fusionnet.train.detectors import Detectors, detector_key, load_detectors, load_or_train_detectors
from fusionnet.train.heads import make_trainer, train, train_head
from fusionnet.train.svm import train_svm

__all__ = [
    "Detectors",
    "detector_key",
    "load_detectors",
    "load_or_train_detectors",
    "make_trainer",
    "train",
    "train_head",
    "train_svm",
]
