"""One default per setting: where a setting has a default both in code (a signature or a constant)
and in the shipped YAML, the two agree. A change to one without the other fails here."""

import inspect

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from fusionnet.cli.compose import compose_option
from fusionnet.config import CONFIG_DIR
from fusionnet.densify import GaussianLikelihood, GPDensifier, StudentTLikelihood, VarianceFactors
from fusionnet.eval.holdout.task import IntervalSettings
from fusionnet.fsd.conv_detector import ConvSettings
from fusionnet.fsd.online import OnlineSettings
from fusionnet.fsd.selfsup import KnnSettings
from fusionnet.fsd.stream import StreamSettings
from fusionnet.ogm.grid import GridSpec
from fusionnet.ogm.memory import MemorySettings, sweep_log_odds


@pytest.fixture(scope="module")
def cfg():
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        c = compose("eval")
        return {k: OmegaConf.to_container(c[k], resolve=True) for k in ("ogm", "eval")}


def _defaults(fn, skip=()):
    return {k: p.default for k, p in inspect.signature(fn).parameters.items()
            if p.default is not inspect.Parameter.empty and k not in skip}  # fmt: skip


def _agree(code: dict, yaml: dict, where: str):
    both = sorted(set(code) & set(yaml))
    assert both, f"{where}: no setting in common (the test has lost its subject)"
    wrong = {k: (code[k], yaml[k]) for k in both if code[k] != yaml[k]}
    assert not wrong, f"{where}: code default vs YAML: {wrong}"
    return both


def test_memory_and_detector_defaults_match_configs_ogm(cfg):
    online = cfg["ogm"]["online"]
    _agree(_defaults(MemorySettings), online["memory"], "MemorySettings vs ogm.online.memory")
    _agree(_defaults(sweep_log_odds), online["memory"], "sweep_log_odds vs ogm.online.memory")
    _agree(_defaults(KnnSettings, ("seed",)), online["selfsup"], "KnnSettings vs ogm.online.selfsup")
    _agree(_defaults(ConvSettings, ("seed",)), online["conv"], "ConvSettings vs ogm.online.conv")
    _agree(_defaults(StreamSettings), online["stream"], "StreamSettings vs ogm.online.stream")
    nested = ("memory", "selfsup", "conv", "stream")  # their classes' defaults, checked above
    plain = {k: v for k, v in online.items() if k not in nested}
    assert _agree(_defaults(OnlineSettings, nested), plain, "OnlineSettings vs ogm.online") == sorted(plain)
    _agree(_defaults(GridSpec), cfg["ogm"], "GridSpec vs ogm")


def test_holdout_defaults_match_configs_eval(cfg):
    ev = {k.removeprefix("interval_"): v for k, v in cfg["eval"].items() if k.startswith("interval_")}
    ev["file"] = cfg["eval"]["intervals_file"]
    both = _agree(_defaults(IntervalSettings), ev, "IntervalSettings vs eval.interval_*")
    assert {"calibration", "range_power", "adaptive", "file"} <= set(both)


def test_the_gps_parts_default_to_their_yaml_options():
    """The GP's scalar settings, its variance factors and each likelihood option: the classes' defaults
    are the shipped YAML's (``context`` None means n // 2, the YAML's 8). The kernel's YAML holds
    values fitted for ``gp.yaml`` and is not a default of the kernel classes."""
    gp = OmegaConf.to_container(compose_option("densifier", "gp"), resolve=True)
    code = _defaults(GPDensifier, ("kernel", "mean", "likelihood", "variance_factors"))
    assert code.pop("context") is None and gp["context"] == gp["patch_size"] // 2
    _agree(code, gp, "GPDensifier vs densifier/gp.yaml")
    _agree(_defaults(VarianceFactors), gp["variance_factors"], "VarianceFactors vs gp.yaml's variance_factors")
    _agree(_defaults(GaussianLikelihood), gp["likelihood"], "GaussianLikelihood vs densifier/likelihood/gaussian")
    t = compose_option("densifier", "gp", overrides=("densifier/likelihood=student_t",)).likelihood
    _agree(_defaults(StudentTLikelihood), OmegaConf.to_container(t), "StudentTLikelihood vs likelihood/student_t")
