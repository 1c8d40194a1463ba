"""Every config file composes, and every object node instantiates (lightning-hydra-template style)."""

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from fusionnet.paths import CONFIG_DIR
from fusionnet.pipeline import build_densifier, densifier_config

GROUPS = {p.parent.name for p in CONFIG_DIR.glob("*/*.yaml")}


@pytest.mark.parametrize("primary", ["eval", "train", "simulate", "project"])
def test_primary_configs_compose(primary):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(primary, return_hydra_config=True)
    assert cfg.paths.root_dir == str(CONFIG_DIR.parent)


@pytest.mark.parametrize("option", sorted(p.relative_to(CONFIG_DIR) for p in CONFIG_DIR.glob("*/*.yaml")), ids=str)
def test_every_group_option_composes_into_eval_or_train(option: Path):
    group, name = option.parent.name, option.stem
    primary = "train" if group in ("trainer",) and name == "ddp" else "eval"
    if group == "experiment" and name.startswith("head_"):
        primary = "train"
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(primary, overrides=[f"{group}={name}"], return_hydra_config=True)
    if group == "densifier":
        instantiate(cfg.densifier)
    if group == "logger" and name == "csv":
        instantiate(cfg.logger, save_dir="/tmp")
    if group == "model":
        instantiate(cfg.model.optimizer)
    if group == "data" and cfg.data.kind == "scenario":
        assert set(cfg.data.scenarios) <= {1, 2, 3, 4, 5, 6}
    if group == "data" and cfg.data.kind == "real":
        from fusionnet.data.frame import LidarCameraFrame

        if Path(cfg.data.reader.root).exists():
            assert isinstance(instantiate(cfg.data.reader), LidarCameraFrame)


@pytest.mark.parametrize("name", sorted(p.stem for p in (CONFIG_DIR / "densifier").glob("*.yaml")))
def test_densifier_configs_instantiate(name):
    m = build_densifier(densifier_config(name))
    assert callable(m)


def test_unknown_densifier_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown densifier"):
        densifier_config("bilateral")


def test_groups_present():
    assert {"data", "densifier", "fsd", "ogm", "model", "trainer", "logger", "paths", "experiment", "sensor"} <= GROUPS
