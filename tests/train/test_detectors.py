"""The cached training step: detectors trained once per configuration, reloaded without running code."""

import pickle

import pytest
import torch
from hydra import compose, initialize_config_dir

from fusionnet.config import CONFIG_DIR
from fusionnet.fsd.head import FSDModule
from fusionnet.train.detectors import detector_key, load_or_train_detectors
from fusionnet.train.heads import load_head
from tests.conftest import SMALL_SCENARIO

SMALL = [
    "experiment=quick",
    *SMALL_SCENARIO,
    "trainer.max_epochs=1",
    "fsd.svm.n_patches=60",
    "fsd.svm.train_frames=2",
    "fsd.svm.detector.folds=3",
]


def _cfg(tmp_path, extra=()):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        return compose(
            "eval",
            overrides=[
                *SMALL,
                f"data.cache_dir={tmp_path / 'seq'}",
                f"model.cache_dir={tmp_path / 'dens'}",
                f"eval.detectors.cache_dir={tmp_path / 'det'}",
                *extra,
            ],
        )


def test_key_follows_what_the_detectors_depend_on(tmp_path):
    base = detector_key(_cfg(tmp_path))
    assert detector_key(_cfg(tmp_path)) == base
    for change in (
        "data.train_seed=5",
        "fsd.svm.n_patches=80",
        "model.width=5",
        "model.densifier=nearest",
        "seed=3",
        "data.train_scenarios=[3]",
        "data.val_seed=null",
    ):
        assert detector_key(_cfg(tmp_path, [change])) != base, change
    # what only the scoring uses does not retrain: a sweep over scored scenarios, test seeds, densifiers
    assert detector_key(_cfg(tmp_path, ["eval.figures=false", "densifier=dct"])) == base
    assert detector_key(_cfg(tmp_path, ["data.scenarios=[3]", "data.test_seed=7"])) == base


class _Payload:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        import pathlib

        return (pathlib.Path.touch, (pathlib.Path(self.marker),))


def test_hostile_checkpoint_is_refused(tmp_path):
    marker = tmp_path / "pwned"
    path = tmp_path / "head.ckpt"
    good = FSDModule(("grey",), 4)
    torch.save({"state_dict": good.state_dict(), "payload": _Payload(str(marker))}, path)
    with pytest.raises(ValueError, match="not a loadable FSDModule checkpoint"):
        load_head(path)
    assert not marker.exists()
    pickle.loads(pickle.dumps(_Payload(str(marker))))  # the payload is live
    assert marker.exists()
    with pytest.raises(FileNotFoundError):
        load_head(tmp_path / "none.ckpt")


def test_heads_trained_in_two_processes_equal_one_after_the_other_then_reused(tmp_path, monkeypatch):
    """Two CPUs: the heads train in two processes; one CPU: in this one, in order. Same weights (each
    head on one thread, its crops restarted from the seed). A second call reuses the cache."""
    import fusionnet.train.detectors as det

    monkeypatch.setattr(det, "usable_cpus", lambda: 1)
    one = load_or_train_detectors(_cfg(tmp_path, [f"eval.detectors.cache_dir={tmp_path / 'a'}"]), print)
    monkeypatch.setattr(det, "usable_cpus", lambda: 2)
    cfg = _cfg(tmp_path, [f"eval.detectors.cache_dir={tmp_path / 'b'}"])
    logs = []
    two = load_or_train_detectors(cfg, logs.append)
    assert sum("trained (" in m for m in logs) == 2 and any("trained and cached" in m for m in logs)
    assert set(one.heads) == set(two.heads) == {"head:grey", "head:grey+depth+logvar"}
    for name in one.heads:
        a, b = one.heads[name].state_dict(), two.heads[name].state_dict()
        assert all(torch.equal(a[k], b[k]) for k in a), name
    logs.clear()
    again = load_or_train_detectors(cfg, logs.append)
    assert any("reused" in m for m in logs) and not any("trained" in m and "SVM" in m for m in logs)
    grey = torch.rand(64, 128)
    assert torch.equal(two.svm.predict_proba(grey), again.svm.predict_proba(grey))
    b = {"grey": grey[None, None], "depth": torch.rand(1, 1, 64, 128), "var": torch.rand(1, 1, 64, 128)}
    for name in two.heads:
        assert torch.equal(two.heads[name](b), again.heads[name](b))
    assert not list((tmp_path / "b").glob(".*"))  # no temporary folder left behind
