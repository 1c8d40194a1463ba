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


def _damaged(tmp_path, change):
    """The shipped svm.npz with one change (``change(arrays)`` edits the dict of arrays)."""
    from fusionnet.train.detectors import SHIPPED_DETECTORS

    with np.load(SHIPPED_DETECTORS / "svm.npz") as z:
        arrays = {k: z[k] for k in z.files}
    change(arrays)
    path = tmp_path / "svm.npz"
    np.savez(path, **arrays)
    return path


def _set_meta(key, value):
    def change(a):
        keys = [str(k) for k in a["meta_keys"]]
        vals = list(a["meta"])
        if value is None:
            i = keys.index(key)
            del keys[i], vals[i]
        else:
            vals[keys.index(key)] = value
        a["meta_keys"], a["meta"] = np.array(keys), np.array(vals, np.float64)

    return change


@pytest.mark.parametrize(
    "change, field",
    [
        (_set_meta("patch", None), "'patch'"),
        (_set_meta("patch", 0), "'patch'"),
        (_set_meta("patch", -16), "'patch'"),
        (_set_meta("patch", 16.5), "'patch'"),
        (lambda a: a.update(fold0_sv=a["fold0_sv"][:, :20]), "fold0_sv"),
        (lambda a: a.update(fold0_gamma=np.array([0.1, 0.2])), "fold0_gamma"),
        (lambda a: a.update(fold0_gamma=np.array(-1.0)), "fold0_gamma"),
        (lambda a: a.update(fold0_dual=a["fold0_dual"][:-1]), "fold0_dual"),
        (lambda a: a.update(fold0_sv=a["fold0_sv"].astype(str)), "fold0_sv"),
        (lambda a: a.pop("fold0_a"), "fold0_a"),
    ],
    ids=[
        "no-patch",
        "patch-0",
        "patch-neg",
        "patch-frac",
        "sv-width",
        "gamma-array",
        "gamma-neg",
        "dual-len",
        "sv-str",
        "no-a",
    ],  # fmt: skip
)
def test_damaged_model_file_is_refused_at_load_naming_the_file_and_field(tmp_path, change, field):
    path = _damaged(tmp_path, change)
    with pytest.raises(ValueError, match="not a saved HOGSVMDetector") as e:
        HOGSVMDetector.load(path)
    assert str(path) in str(e.value) and field in str(e.value) and "\n" not in str(e.value)


def test_the_shipped_model_still_loads_and_predicts():
    from fusionnet.train.detectors import SHIPPED_DETECTORS

    det = HOGSVMDetector.load(SHIPPED_DETECTORS / "svm.npz")
    p = det.predict(torch.rand(64, 96, generator=torch.Generator().manual_seed(0)))
    assert p.shape == (64, 96) and bool(((p >= 0) & (p <= 1)).all())
