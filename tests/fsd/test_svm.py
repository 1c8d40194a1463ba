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
    path = det.save(tmp_path / "svm.joblib")
    assert torch.equal(HOGSVMDetector.load(path).predict_proba(grey), p)


def test_errors(tmp_path):
    grey, free = _frame(0)
    with pytest.raises(ValueError, match="one class"):
        HOGSVMDetector().fit([grey], [torch.ones_like(free)])
    with pytest.raises(RuntimeError, match="not fitted"):
        HOGSVMDetector().predict(grey)
    with pytest.raises(FileNotFoundError):
        HOGSVMDetector.load(tmp_path / "none.joblib")
    (tmp_path / "bad.joblib").write_bytes(b"junk")
    with pytest.raises(Exception):  # noqa: B017 - joblib raises its own unpickling errors
        HOGSVMDetector.load(tmp_path / "bad.joblib")


def test_patch_labels_majority():
    free = torch.zeros(32, 32, dtype=torch.bool)
    free[:, :16] = True
    free[:9, 16:] = True  # 9 of 16 rows of the top-right patch
    assert patch_labels(free).tolist() == [True, True, True, False]
