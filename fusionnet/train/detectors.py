"""The trained image-side detectors (:class:`Detectors`) and where a trained set lives: the package's
(:data:`SHIPPED_DETECTORS`, with the key of its training) and the cache's keys. Training them from
the configuration: :mod:`fusionnet.cli.training`."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import fusionnet
from fusionnet.fsd.svm import HOGSVMDetector


@dataclass
class Detectors:
    """Trained image-side detectors: the HOG + SVM (or None), the learned heads by name, and the
    densifier whose output the heads take."""

    svm: HOGSVMDetector | None = None
    heads: dict = field(default_factory=dict)
    head_densifier: str | None = None


SHIPPED_DETECTORS = Path(fusionnet.__file__).resolve().parent / "fsd" / "weights" / "detectors"
"""The detectors shipped in the package (``svm.npz``, ``heads/*.ckpt``, ``config.json`` with their
key): the default configuration's, trained on the built-in training rendering by
``scripts/export_weights.py``."""
CACHE_KEYS = ("cache_densified", "cache_dir")  # where inputs are kept, not what is trained
NOT_TRAINING = ("_target_", "scenarios", "test_seed", "cache_dir", "num_workers")
"""Data settings the detectors do not depend on: a sweep over scored scenarios, test seeds or
densifiers reuses one set (they train on ``train_scenarios``' training renderings)."""


def saved_key(folder: str | Path) -> str | None:
    """The key a detectors folder was trained under (its ``config.json``), None if it has none."""
    try:
        return json.loads((Path(folder) / "config.json").read_text()).get("key")
    except (OSError, ValueError, AttributeError):
        return None
