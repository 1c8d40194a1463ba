"""The cached training step: detectors trained once per configuration, reloaded without running code."""

import pickle

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from fusionnet.cli.training import detector_key, load_or_train_detectors
from fusionnet.config import CONFIG_DIR
from fusionnet.fsd.head import FSDModule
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


def test_train_once_then_reuse(tmp_path, monkeypatch):
    from fusionnet.data.datamodule import DensifiedFrames

    restarts = []
    real = DensifiedFrames.restart
    monkeypatch.setattr(DensifiedFrames, "restart", lambda self: (restarts.append(1), real(self)))
    cfg = _cfg(tmp_path)
    logs = []
    first = load_or_train_detectors(cfg, logs.append)
    assert len(restarts) == 2  # each head's fit starts its crops from the seed
    assert any("trained and cached" in m for m in logs)
    logs.clear()
    again = load_or_train_detectors(cfg, logs.append)
    assert any("reused" in m for m in logs) and not any("trained" in m and "SVM" in m for m in logs)
    assert set(first.heads) == set(again.heads) == {"head:grey", "head:grey+depth+logvar"}
    grey = torch.rand(64, 128)
    assert torch.equal(first.svm.predict_proba(grey), again.svm.predict_proba(grey))
    b = {"grey": grey[None, None], "depth": torch.rand(1, 1, 64, 128), "var": torch.rand(1, 1, 64, 128)}
    for name in first.heads:
        assert torch.equal(first.heads[name](b), again.heads[name](b))
    assert not list((tmp_path / "det").glob(".*"))  # no temporary folder left behind


def test_head_crops_restart_from_the_seed():
    """Each fit draws the same crops (train_head restarts them): a head's weights do not depend on
    the heads trained before it on the same data module."""
    from fusionnet.data.datamodule import DensifiedFrames
    from fusionnet.data.frame import Frame

    class Flat(torch.nn.Module):
        def forward(self, grey, sparse):
            return torch.ones_like(grey), None

    f = Frame(points=torch.zeros(1, 3), rgb=np.zeros((40, 60, 3), np.uint8), camera=None, extrinsics=None,
              gt_range=torch.ones(40, 60), gt_free=torch.ones(40, 60, dtype=torch.bool))  # fmt: skip
    f.__dict__["grey"] = torch.rand(40, 60, generator=torch.Generator().manual_seed(0))
    f.__dict__["sparse"] = torch.zeros(40, 60)
    ds = DensifiedFrames([f], Flat(), crop=16, seed=5)
    first = [ds[0]["grey"] for _ in range(3)]
    assert not torch.equal(first[0], first[1])  # crops differ within a fit
    ds.restart()
    assert all(torch.equal(a, ds[0]["grey"]) for a in first)
