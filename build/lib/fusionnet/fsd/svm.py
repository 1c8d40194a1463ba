"""Image-only free-space baseline: HOG features of 16 x 16 patches + RBF-kernel SVM (SPEC §4 item 2).

Model selection: C and gamma by 10-fold stratified cross-validation (``GridSearchCV``); calibrated
probabilities by ``CalibratedClassifierCV`` (``SVC(probability=True)`` is deprecated).
"""

from __future__ import annotations

from pathlib import Path

import joblib
import numpy as np
import torch
import torch.nn.functional as F
from sklearn.calibration import CalibratedClassifierCV
from sklearn.model_selection import GridSearchCV, StratifiedKFold
from sklearn.svm import SVC

from fusionnet.features.hog import extract_patches, hog_patches


def patch_labels(free: torch.Tensor, size: int = 16) -> torch.Tensor:
    """Majority label (bool) of each patch of (H, W) masks, row-major (as :func:`extract_patches`)."""
    return extract_patches(free[None, None].float(), size).mean((1, 2)) > 0.5


def _pad(grey: torch.Tensor, size: int) -> torch.Tensor:
    H, W = grey.shape
    return F.pad(grey[None, None], (0, -W % size, 0, -H % size), mode="replicate")


class HOGSVMDetector:
    """HOG + RBF-SVM free-space classifier on image patches.

    Args:
        patch: patch size (16).
        C, gamma: grids searched by cross-validation.
        folds: CV folds (10).
        seed: sampling / CV seed.
    """

    def __init__(self, patch: int = 16, C=(1.0, 10.0, 100.0), gamma=(0.1, 1.0, 10.0), folds: int = 10, seed: int = 0):
        self.patch, self.C, self.gamma, self.folds, self.seed = patch, list(C), list(gamma), folds, seed
        self.model = None
        self.best_params_: dict | None = None
        self.cv_score_: float | None = None

    def features(self, grey: torch.Tensor) -> np.ndarray:
        """HOG features (n_patches, 36) of an (H, W) grey image (padded to whole patches)."""
        return hog_patches(extract_patches(_pad(grey.double(), self.patch), self.patch)).numpy()

    def fit(self, greys: list[torch.Tensor], frees: list[torch.Tensor], n_patches: int = 1200) -> HOGSVMDetector:
        """Train on ``n_patches`` patches drawn (stratified by label, seeded) from the given frames."""
        if len(greys) != len(frees) or not greys:
            raise ValueError("need the same, non-zero number of grey images and free-space masks")
        X = np.concatenate([self.features(g) for g in greys])
        y = np.concatenate([patch_labels(_pad(f.float(), self.patch)[0, 0] > 0.5, self.patch).numpy() for f in frees])
        if len(np.unique(y)) < 2:
            raise ValueError("training patches are all of one class")
        rng = np.random.default_rng(self.seed)
        idx = np.concatenate([rng.permutation(np.flatnonzero(y == c))[: n_patches // 2] for c in (False, True)])
        X, y = X[idx], y[idx]
        folds = min(self.folds, int(min(y.sum(), (~y).sum())))
        cv = StratifiedKFold(folds, shuffle=True, random_state=self.seed)
        search = GridSearchCV(SVC(kernel="rbf"), {"C": self.C, "gamma": self.gamma}, cv=cv, n_jobs=1)
        search.fit(X, y)
        self.best_params_, self.cv_score_ = search.best_params_, float(search.best_score_)
        self.model = CalibratedClassifierCV(SVC(kernel="rbf", **search.best_params_), cv=min(5, folds))
        self.model.fit(X, y)
        self.n_train_ = len(y)
        return self

    def predict_proba(self, grey: torch.Tensor) -> torch.Tensor:
        """Per-pixel probability of free space (H, W) (each patch's value over its pixels)."""
        if self.model is None:
            raise RuntimeError("HOGSVMDetector is not fitted; call fit() or load()")
        H, W = grey.shape
        p = self.model.predict_proba(self.features(grey))[:, 1]
        gh, gw = -(-H // self.patch), -(-W // self.patch)
        img = torch.from_numpy(p).float().reshape(gh, gw)
        img = img.repeat_interleave(self.patch, 0).repeat_interleave(self.patch, 1)
        return img[:H, :W]

    def predict(self, grey: torch.Tensor) -> torch.Tensor:
        return self.predict_proba(grey) > 0.5

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        joblib.dump(
            {"patch": self.patch, "model": self.model, "best_params": self.best_params_, "cv_score": self.cv_score_},
            path,
        )
        return path

    @classmethod
    def load(cls, path: str | Path) -> HOGSVMDetector:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"SVM model not found: {path}")
        try:
            d = joblib.load(path)
            det = cls(patch=d["patch"])
            det.model, det.best_params_, det.cv_score_ = d["model"], d["best_params"], d["cv_score"]
        except (KeyError, EOFError, ValueError, TypeError) as e:
            raise ValueError(f"{path}: not a saved HOGSVMDetector ({e})") from None
        return det
