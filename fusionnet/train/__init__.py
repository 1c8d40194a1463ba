"""The trained image-side detectors and where a trained set lives (the package's, the cache's keys),
loading a learned head, and the probabilistic fusion's fit. Training from the configuration:
:mod:`fusionnet.cli.training`."""

from fusionnet.train.detectors import SHIPPED_DETECTORS, Detectors, saved_key
from fusionnet.train.heads import load_head

__all__ = ["SHIPPED_DETECTORS", "Detectors", "load_head", "saved_key"]
