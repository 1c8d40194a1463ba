"""The detectors and fusion weights shipped in the package: they are the default configuration's
(same key, wherever the checkout lies), the evaluation uses them instead of training, and any change
of what they depend on, or ``eval.detectors.pretrained=false``, trains instead."""

from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

import fusionnet.cli.training as training
from fusionnet.cli.evaluate import build_methods, fusion_parts
from fusionnet.cli.training import detector_key, load_or_train_detectors
from fusionnet.config import CONFIG_DIR
from fusionnet.eval.online_methods import ProbabilisticFusion
from fusionnet.fsd.fusion_model import SHIPPED
from fusionnet.pipeline import shipped_fusion
from fusionnet.train.detectors import SHIPPED_DETECTORS, saved_key
from fusionnet.train.fusion import fusion_key, load_or_fit_fusion, shipped_fusion_models


def _cfg(tmp_path, *extra):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        return compose("eval", overrides=[f"paths.root_dir={tmp_path}", *extra])


class Trained(Exception):
    pass


def _no_training(*args, **kwargs):
    raise Trained


def test_the_shipped_weights_are_the_default_configurations(tmp_path):
    cfg = _cfg(tmp_path / "elsewhere")  # the key holds no path: a clone anywhere finds them
    assert saved_key(SHIPPED_DETECTORS) == detector_key(cfg)
    method = next(m for m in build_methods(cfg).values() if isinstance(m, ProbabilisticFusion))
    key = fusion_key(fusion_parts(cfg, instantiate(cfg.data.scenes), method))
    models = shipped_fusion_models(SHIPPED, key)
    assert models is not None and set(models) == {"calibrated", "safe"}
    assert torch.equal(models["safe"].weights, shipped_fusion("safe").weights)
    assert shipped_fusion_models(SHIPPED, "0" * 16) is None


def test_the_fast_presets_weights_are_those_its_settings_fit():
    """``fusion_fast_*.json`` were fitted with the fast preset's settings (the densifier ``gp_fast``,
    the vote coarse to fine), which the pipeline's preset uses."""
    from fusionnet.pipeline import default_densifier, preset

    cfg = _cfg(Path("/elsewhere"), "method.fusion_probabilistic.densifier=gp_fast", "ogm.online.selfsup.refine=true")
    method = next(m for m in build_methods(cfg).values() if isinstance(m, ProbabilisticFusion))
    key = fusion_key(fusion_parts(cfg, instantiate(cfg.data.scenes), method))
    models = shipped_fusion_models(SHIPPED, key)
    assert models is not None and set(models) == {"calibrated", "safe"}
    kw = preset("fast", "safe")
    assert torch.equal(kw["fusion"].weights, models["safe"].weights)
    assert kw["online"] == {"selfsup": {"refine": True}} and method.online.selfsup.refine is True
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        gp = instantiate(compose("eval", overrides=["densifier=gp_fast"]).densifier)
    ref = kw["densifier"]
    assert str(gp) == str(ref) == str(default_densifier(max_points=128))
    assert (gp.context, gp.max_points) == (ref.context, ref.max_points) == (8, 128)
    with pytest.raises(ValueError, match="unknown preset"):
        preset("turbo")


def test_the_evaluation_loads_the_shipped_detectors_instead_of_training(tmp_path, monkeypatch):
    monkeypatch.setattr(training, "_train_into", _no_training)
    logs: list[str] = []
    found = load_or_train_detectors(_cfg(tmp_path), logs.append)
    assert "package's" in logs[-1] and found.svm is not None
    assert set(found.heads) == {"head:grey", "head:depth", "head:depth+logvar", "head:grey+depth+logvar"}
    grey = torch.rand(1, 1, 64, 128, generator=torch.Generator().manual_seed(0))
    p = found.heads["head:grey"]({"grey": grey})
    assert p.shape == (1, 1, 64, 128) and torch.isfinite(p).all()
    for other in ("eval.detectors.pretrained=false", "trainer.max_epochs=3", "data.train_seed=5", "seed=1"):
        with pytest.raises(Trained):  # a setting the training depends on, or asked not to: trained
            load_or_train_detectors(_cfg(tmp_path, other), logs.append)


def test_fusion_weights_come_from_the_cache_the_package_or_a_fit(tmp_path):
    parts = {"any": "settings"}
    key = fusion_key(parts)
    shipped = tmp_path / "shipped"
    shipped.mkdir()
    for name in ("calibrated", "safe"):
        m = shipped_fusion(name)
        m.info = {**m.info, "key": key}
        m.save(shipped / f"fusion_{name}.json")
    logs: list[str] = []
    got = load_or_fit_fusion(tmp_path / "cache", parts, _no_training, logs.append, shipped)
    assert set(got) == {"calibrated", "safe"} and "package's" in logs[-1]
    with pytest.raises(Trained):  # other settings: the shipped ones do not apply
        load_or_fit_fusion(tmp_path / "cache", {"other": 1}, _no_training, logs.append, shipped)
    with pytest.raises(Trained):  # none shipped
        load_or_fit_fusion(tmp_path / "cache", parts, _no_training, logs.append, None)

    def fit():
        return {"calibrated": shipped_fusion("calibrated")}, 10

    fitted = load_or_fit_fusion(tmp_path / "cache", {"third": 1}, fit, logs.append, shipped)
    assert fitted["calibrated"].info["key"] == fusion_key({"third": 1})  # a fit records its key
    again = load_or_fit_fusion(tmp_path / "cache", {"third": 1}, _no_training, logs.append, shipped)
    assert "reused" in logs[-1] and torch.equal(again["calibrated"].weights, fitted["calibrated"].weights)
