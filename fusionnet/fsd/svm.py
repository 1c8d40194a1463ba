"""Image-only free-space baseline: HOG features of 16 x 16 patches + RBF-kernel SVM (SPEC §4 item 2).

Model selection: C and gamma by 10-fold stratified cross-validation (``GridSearchCV``); calibrated
probabilities by ``CalibratedClassifierCV`` (``SVC(probability=True)`` is deprecated).

A trained detector is saved as plain arrays in an ``.npz`` (support vectors, dual coefficients,
intercepts, RBF gamma and the sigmoid calibration of each fold), never a pickle: loading a model
file from someone else cannot run code.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from sklearn.calibration import CalibratedClassifierCV
from sklearn.model_selection import GridSearchCV, StratifiedKFold
from sklearn.svm import SVC

from fusionnet.data.budget import load_npz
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
        self.model: Any = None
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
        """Write the fitted detector as plain arrays (``.npz``, no pickle)."""
        if self.model is None:
            raise RuntimeError("HOGSVMDetector is not fitted; nothing to save")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        rbf = self.model if isinstance(self.model, CalibratedRBF) else CalibratedRBF.from_sklearn(self.model)
        arrays = {f"fold{i}_{k}": v for i, fold in enumerate(rbf.folds) for k, v in fold.items()}
        meta = {"patch": self.patch, "n_folds": len(rbf.folds), "cv_score": self.cv_score_ or math.nan}
        meta.update({f"best_{k}": float(v) for k, v in (self.best_params_ or {}).items()})
        np.savez(
            path,
            format=np.array(MODEL_FORMAT),
            meta_keys=np.array(list(meta)),
            meta=np.array(list(meta.values()), np.float64),
            **arrays,
        )
        return path

    @classmethod
    def load(cls, path: str | Path) -> HOGSVMDetector:
        """Read a detector written by :meth:`save`; anything else (a pickle, a truncated or foreign
        file) is refused with a ``ValueError`` naming the file, without executing it."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"SVM model not found: {path}")
        try:
            z = load_npz(path, MODEL_BYTES)
        except ValueError as e:
            raise ValueError(f"{path}: not a saved HOGSVMDetector ({str(e).removeprefix(f'{path}: ')})") from None
        try:
            if "format" not in z or z["format"].dtype.kind != "U" or str(z["format"]) != MODEL_FORMAT:
                raise ValueError(f"not a {MODEL_FORMAT} file")
            meta = dict(zip((str(k) for k in z["meta_keys"]), (float(v) for v in z["meta"]), strict=True))
            n_folds = meta["n_folds"]
            if not (n_folds.is_integer() and 1 <= n_folds <= 100):
                raise ValueError(f"n_folds {n_folds} is not a fold count")
            if "patch" not in meta:
                raise ValueError("meta has no 'patch' (the patch size)")
            patch = meta["patch"]
            if not (np.isfinite(patch) and patch.is_integer() and 16 <= patch <= 512):
                raise ValueError(f"meta 'patch' must be an integer from 16 to 512 pixels, got {patch}")
            width = int(hog_patches(torch.zeros(1, int(patch), int(patch), dtype=torch.float64)).shape[1])
            folds = []
            for i in range(int(n_folds)):
                fold = {}
                for k in CalibratedRBF.KEYS:
                    name = f"fold{i}_{k}"
                    if name not in z:
                        raise ValueError(f"no array {name!r}")
                    v = z[name]
                    if v.dtype.kind not in "fiu":
                        raise ValueError(f"{name} must be numbers, got dtype {v.dtype}")
                    want = {"sv": 2, "dual": 1}.get(k, 0)
                    if v.ndim != want:
                        raise ValueError(f"{name} must have {want} dimension(s), got shape {v.shape}")
                    fold[k] = v.astype(np.float64)
                if fold["sv"].shape[1] != width:
                    raise ValueError(f"fold{i}_sv rows are {fold['sv'].shape[1]} wide; HOG of {int(patch)}-pixel "
                                     f"patches is {width}")  # fmt: skip
                if fold["dual"].shape != (fold["sv"].shape[0],):
                    raise ValueError(f"fold{i}_dual {fold['dual'].shape} does not match fold{i}_sv {fold['sv'].shape}")
                if not fold["gamma"] > 0:
                    raise ValueError(f"fold{i}_gamma must be positive, got {float(fold['gamma'])}")
                folds.append(fold)
            bad = [f"fold{i}_{k}" for i, f in enumerate(folds) for k, v in f.items() if not np.isfinite(v).all()]
            if bad or not all(np.isfinite(v) for v in meta.values()):
                raise ValueError(f"non-finite values in {bad or 'meta'}")
        except (ValueError, KeyError, TypeError) as e:
            raise ValueError(f"{path}: not a saved HOGSVMDetector ({e})") from None
        det = cls(patch=int(meta["patch"]))
        det.model = CalibratedRBF(folds)
        det.cv_score_ = meta["cv_score"]
        det.best_params_ = {k[5:]: v for k, v in meta.items() if k.startswith("best_")}
        return det


MODEL_FORMAT = "fusionnet-hog-svm-v1"
MODEL_BYTES = 64 << 20  # a trained detector's support vectors are a few MB


class CalibratedRBF:
    """The prediction of a fitted ``CalibratedClassifierCV(SVC(kernel="rbf"), method="sigmoid")`` from
    plain arrays: per fold ``f(x) = sum_j dual_j exp(-gamma |x - sv_j|^2) + intercept`` and
    ``p(free) = 1 / (1 + exp(a f + b))``, averaged over the folds."""

    KEYS = ("sv", "dual", "intercept", "gamma", "a", "b")

    def __init__(self, folds: list[dict]):
        for f in folds:
            if f["sv"].ndim != 2 or f["dual"].shape != (f["sv"].shape[0],):
                raise ValueError(f"inconsistent support vectors {f['sv'].shape} / coefficients {f['dual'].shape}")
        if not folds:
            raise ValueError("no calibrated fold")
        self.folds = folds

    @classmethod
    def from_sklearn(cls, model: CalibratedClassifierCV) -> CalibratedRBF:
        folds = []
        for cc in model.calibrated_classifiers_:
            svc, cal = cc.estimator, cc.calibrators[0]
            if not isinstance(svc, SVC) or svc.kernel != "rbf" or not hasattr(cal, "a_"):
                raise ValueError("only sigmoid-calibrated RBF SVCs can be saved")
            folds.append(
                {
                    "sv": svc.support_vectors_.astype(np.float64),
                    "dual": svc.dual_coef_[0].astype(np.float64),
                    "intercept": np.float64(svc.intercept_[0]),
                    "gamma": np.float64(svc._gamma),
                    "a": np.float64(cal.a_),
                    "b": np.float64(cal.b_),
                }
            )
        return cls(folds)

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        """(n, 2) class probabilities (not free, free) of (n, d) features."""
        X = np.asarray(X, np.float64)
        p = np.zeros(len(X))
        for f in self.folds:
            d2 = (X**2).sum(1)[:, None] + (f["sv"] ** 2).sum(1)[None] - 2 * X @ f["sv"].T
            dec = np.exp(-f["gamma"] * np.maximum(d2, 0)) @ f["dual"] + f["intercept"]
            p += 1.0 / (1.0 + np.exp(f["a"] * dec + f["b"]))
        p /= len(self.folds)
        return np.stack([1 - p, p], 1)
