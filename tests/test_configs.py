"""Every config option composes, and every object node in it instantiates to the right type
(lightning-hydra-template style): not only ``callable(...)``."""

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.utils import get_class, get_method, instantiate
from omegaconf import DictConfig, ListConfig, OmegaConf

from fusionnet.cli.compose import compose_option
from fusionnet.config import CONFIG_DIR, group_options

OPTIONS = sorted(p.relative_to(CONFIG_DIR) for p in CONFIG_DIR.glob("*/**/*.yaml"))


def _object_nodes(node, path=""):
    """(path, node) of every top-most sub-node with a ``_target_``."""
    if isinstance(node, DictConfig):
        if "_target_" in node:
            yield path, node
            return
        for k in node:
            if not path and k in ("hydra", "paths"):
                continue  # run-time values (output_dir needs a running app), no objects
            if not OmegaConf.is_missing(node, k):
                yield from _object_nodes(node[k], f"{path}.{k}" if path else str(k))
    elif isinstance(node, ListConfig):
        for i, v in enumerate(node):
            yield from _object_nodes(v, f"{path}[{i}]")


def _expected_type(target: str):
    try:
        return get_class(target)
    except Exception:
        return None  # a function (e.g. a reader or Extrinsics.paper): checked by calling it


def _primary(group: str, name: str) -> str:
    if group == "trainer" and name == "ddp":
        return "train"
    if group == "experiment" and name.startswith("head_"):
        return "train"
    return "eval"


SETTINGS_ONLY = {"paths", "ogm", "sensor"}
"""Groups of plain settings, read by interpolation into the object nodes that use them."""


@pytest.mark.parametrize("option", OPTIONS, ids=str)
def test_every_option_composes_and_instantiates(option: Path, tmp_path):
    group, name = str(option.parent), option.stem
    overrides = [f"{group}={name}"]
    if group.startswith("densifier/"):  # a nested group (kernel, mean, likelihood): chosen inside a GP
        overrides.insert(0, "densifier=gp")
    if group == "task":  # included by the data configs (data.task), not chosen on its own
        overrides = ["data=kitti_object"]
    if (group, name) == ("data", "sequence"):  # its folder is the user's to name (data.path=???)
        overrides.append(f"data.path={tmp_path}")
    if group == "logger" and name == "tensorboard":
        pytest.importorskip("tensorboard", reason="tensorboard logger needs the tensorboard package")
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(_primary(group, name), overrides=overrides, return_hydra_config=True)
    root = "data" if group == "task" else group.split("/")[0]
    node = cfg if root in ("experiment", "paths") else cfg[root]
    built = 0
    for path, obj in _object_nodes(node, "" if node is cfg else root):
        if path.endswith("reader") and not Path(obj.root).exists():
            continue  # shared data absent on this machine
        kwargs = {"save_dir": str(tmp_path)} if path.startswith("logger") else {}
        value = instantiate(obj, **kwargs)
        want = _expected_type(obj._target_)
        if want is not None:
            assert isinstance(value, want), (path, type(value), want)
        else:
            assert value is not None and callable(get_method(obj._target_)), path
        built += 1
    if group.startswith("densifier/"):  # the part the GP was built with is the option's class
        part = group.split("/")[1]
        built_part = getattr(instantiate(cfg.densifier), part)
        assert type(built_part) is get_class(cfg.densifier[part]._target_)
    if root not in SETTINGS_ONLY:
        assert built > 0, f"{option}: no object node to instantiate"


def test_primary_configs_compose():
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        for primary in ("eval", "train", "simulate", "project"):
            cfg = compose(primary, return_hydra_config=True)
            assert cfg.paths.root_dir == str(CONFIG_DIR.parent)


@pytest.mark.parametrize("name", group_options("densifier"))
def test_densifier_options_build_modules_that_run(name):
    import torch

    m = instantiate(compose_option("densifier", name))
    grey = torch.rand(1, 1, 32, 48)
    sparse = torch.zeros(1, 1, 32, 48)
    sparse[..., ::4, ::3] = 5.0 + torch.rand(1, 1, 8, 16)
    depth, var = m(grey, sparse)
    assert depth.shape == grey.shape and torch.isfinite(depth).all()
    assert var is None or (var.shape == grey.shape and (var >= 0).all())


def test_kernel_is_a_nested_group():
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=["densifier=gp", "densifier/kernel=matern52"])
    from fusionnet.densify import GPDensifier, Matern52Kernel

    m = instantiate(cfg.densifier)
    assert isinstance(m, GPDensifier) and isinstance(m.kernel, Matern52Kernel)


def test_rig_comes_from_the_sensor_group():
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=["sensor.h_l=0.8"])
    dm = instantiate(cfg.data.scenes)
    assert dm.rig["h_l"] == 0.8 and "rig" in str(dm.sequence_dir(1, 0))
    assert "extrinsics" not in cfg.sensor and "spec" not in cfg.ogm  # no node that nothing reads
    from fusionnet.data.sim.simulator import Rig

    # the source carries its sensor: the renderer's LiDAR at the rig's height (the regions' geometry)
    assert dm.lidar.mount_height == 0.8 and dm.lidar.elevations_deg == Rig().lidar.elevations_deg


def test_unknown_option_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown densifier 'bilateral'"):
        compose_option("densifier", "bilateral")


def test_groups_present():
    groups = {p.parent.name for p in CONFIG_DIR.glob("*/*.yaml")}
    need = {"data", "densifier", "method", "fsd", "ogm", "model", "trainer", "logger", "paths", "experiment", "sensor"}
    assert need <= groups
