"""Train the HOG + RBF-SVM image detector on frames of the training rendering."""

from __future__ import annotations

import numpy as np
from hydra.utils import instantiate
from omegaconf import DictConfig

from fusionnet.data.frame import Frame
from fusionnet.fsd.svm import HOGSVMDetector


def train_svm(svm_cfg: DictConfig, frames: list[Frame], seed: int = 0) -> HOGSVMDetector:
    """Fit ``svm_cfg.detector`` (a ``HOGSVMDetector`` node) on ``svm_cfg.n_patches`` balanced patches
    of ``svm_cfg.train_frames`` frames drawn (seeded) from ``frames``."""
    if not frames:
        raise ValueError("no training frames for the SVM")
    rng = np.random.default_rng(seed)
    k = min(svm_cfg.train_frames, len(frames))
    pick = [frames[i] for i in sorted(rng.choice(len(frames), k, replace=False))]
    det = instantiate(svm_cfg.detector, seed=seed)
    return det.fit([f.grey for f in pick], [f.gt_free for f in pick], n_patches=svm_cfg.n_patches)
