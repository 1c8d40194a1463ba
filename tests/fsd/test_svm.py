import pathlib
import pickle

import numpy as np
import pytest
import torch

from fusionnet.fsd import HOGSVMDetector, patch_labels


def _frame(seed):
    """Left half: smooth (free floor); right half: strong vertical stripes (obstacles)."""
    g = torch.Generator().manual_seed(seed)
    grey = 0.5 + 0.02 * torch.rand(64, 96, generator=g)
    cols = torch.arange(48)
    grey[:, 48:] = 0.2 + 0.6 * ((cols // 3) % 2).float() + 0.05 * torch.rand(64, 48, generator=g)
    free = torch.zeros(64, 96, dtype=torch.bool)
    free[:, :48] = True
    return grey, free


def test_fit_predict_save_load(tmp_path):
    frames = [_frame(s) for s in range(4)]
    det = HOGSVMDetector(C=(1.0, 10.0), gamma=(0.1, 1.0), folds=10, seed=0)
    det.fit([g for g, _ in frames], [f for _, f in frames], n_patches=80)
    assert det.best_params_["C"] in (1.0, 10.0) and det.cv_score_ > 0.9
    grey, free = _frame(9)
    p = det.predict_proba(grey)
    assert p.shape == grey.shape
    assert ((p > 0.5) == free).float().mean() > 0.95
    path = det.save(tmp_path / "svm.npz")
    loaded = HOGSVMDetector.load(path)
    # the plain-array predictor against scikit-learn's own CalibratedClassifierCV
    assert torch.allclose(loaded.predict_proba(grey), p, atol=1e-6)
    X = det.features(grey)
    assert np.allclose(loaded.model.predict_proba(X), det.model.predict_proba(X), atol=1e-9)
    assert loaded.best_params_ == det.best_params_ and loaded.cv_score_ == pytest.approx(det.cv_score_)


def test_errors(tmp_path):
    grey, free = _frame(0)
    with pytest.raises(ValueError, match="one class"):
        HOGSVMDetector().fit([grey], [torch.ones_like(free)])
    with pytest.raises(RuntimeError, match="not fitted"):
        HOGSVMDetector().predict(grey)
    with pytest.raises(FileNotFoundError):
        HOGSVMDetector.load(tmp_path / "none.joblib")
    (tmp_path / "bad.npz").write_bytes(b"junk")
    with pytest.raises(ValueError, match="bad.npz: not a saved HOGSVMDetector"):
        HOGSVMDetector.load(tmp_path / "bad.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="not a saved HOGSVMDetector"):
        HOGSVMDetector.load(tmp_path / "other.npz")
    with pytest.raises(RuntimeError, match="nothing to save"):
        HOGSVMDetector().save(tmp_path / "x.npz")


class _Payload:
    """Unpickling this creates a marker file: what a hostile model file would do."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (pathlib.Path.touch, (pathlib.Path(self.marker),))


@pytest.mark.parametrize("wrap", ["pickle", "npz_object"])
def test_hostile_model_file_is_refused_without_running_it(tmp_path, wrap):
    marker = tmp_path / "pwned"
    path = tmp_path / "svm.npz"
    if wrap == "pickle":  # a joblib/pickle model file renamed
        path.write_bytes(pickle.dumps({"patch": 16, "model": _Payload(str(marker))}))
    else:  # an npz whose array is a pickled object
        np.savez(path, format=np.array("fusionnet-hog-svm-v1"), meta=np.array([_Payload(str(marker))], dtype=object))
    with pytest.raises(ValueError, match="not a saved HOGSVMDetector"):
        HOGSVMDetector.load(path)
    assert not marker.exists()
    pickle.loads(path.read_bytes()) if wrap == "pickle" else None  # the payload is live: it does run
    assert marker.exists() == (wrap == "pickle")


def test_patch_labels_majority():
    free = torch.zeros(32, 32, dtype=torch.bool)
    free[:, :16] = True
    free[:9, 16:] = True  # 9 of 16 rows of the top-right patch
    assert patch_labels(free).tolist() == [True, True, True, False]
