"""Hydra's compose API for the commands and their assembly (:mod:`fusionnet.cli.evaluate`,
:mod:`fusionnet.cli.training`): one option of a config group composed by name (inside or outside a
running app), a densifier by name (a shipped option, a user config or a YAML path), the option a
composed config chose. Nothing below the CLI composes configs: it receives built objects."""

from __future__ import annotations

import copy
import functools
from contextlib import contextmanager
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from fusionnet.config import CONFIG_DIR, group_options, user_config_dir


@contextmanager
def hydra_context():
    """Hydra's compose API inside a running app (its GlobalHydra) or outside one (tests, scripts)."""
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():
        yield
    else:
        with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
            yield


def compose_option(group: str, name: str, primary: str = "eval", overrides: tuple[str, ...] = ()) -> DictConfig:
    """The node ``configs/<group>/<name>.yaml`` composes to (nested groups and defaults lists applied
    by Hydra itself), as selected in the ``primary`` config, with further ``overrides`` (e.g. a
    nested group: ``densifier/kernel=matern52``).

    Raises:
        ValueError: unknown option (the message lists the known ones).
    """
    if name not in group_options(group):
        raise ValueError(f"unknown {group} {name!r}; known: {group_options(group)}")
    return copy.deepcopy(_composed(group, name, primary, tuple(overrides)))[group]


@functools.lru_cache(maxsize=64)
def _composed(group: str, name: str, primary: str, overrides: tuple[str, ...]) -> DictConfig:
    """The whole ``primary`` config with ``group=name``, composed once per process (a composition
    takes Hydra ~0.3-0.5 s; the shipped configs do not change while it runs). Callers get copies."""
    from hydra import compose

    with hydra_context():
        return compose(primary, overrides=[f"{group}={name}", *overrides])


MOVED_GP_SETTINGS = {
    "noise_std": "likelihood.noise_std", "noise_floor": "likelihood.noise_floor",
    "noise_model": "likelihood (densifier/likelihood option)", "nu": "likelihood.nu",
    "irls_iters": "likelihood.irls_iters", "prior": "mean.prior", "variance_scale": "variance_factors.scale",
    "spread_variance": "variance_factors.spread", "prior_variance_scale": "variance_factors.prior_scale",
    "calibration": "variance_factors",
}  # fmt: skip
"""Top-level GP settings of configs written by older versions -> where they live now: the flat settings
of fusionnet 0.2 (before the GP was composed of parts) and 0.3 pre-releases' ``calibration`` (renamed
``variance_factors``: "calibration" is the rig's camera-LiDAR calibration only)."""


def densifier_config(name: str, overrides: tuple[str, ...] = ()) -> DictConfig:
    """A densifier node by name: a ``configs/densifier/`` option (with Hydra ``overrides``, e.g.
    ``densifier/likelihood=student_t``), a config ``fusionnet-fit name=`` wrote
    (:func:`user_config_dir`), or a path to such a YAML (its ``defaults`` base composed first).

    Raises:
        ValueError: none of these (the message lists the shipped options and where it looked), or
            overrides for a densifier that is not a shipped option.
    """
    name = str(name)
    if name in group_options("densifier"):
        return compose_option("densifier", name, overrides=tuple(overrides))
    if overrides:
        raise ValueError(f"densifier {name!r}: overrides {list(overrides)} apply to configs/densifier options only")
    path = Path(name) if name.endswith((".yaml", ".yml")) else user_config_dir() / "densifier" / f"{name}.yaml"
    if not path.is_file():
        raise ValueError(
            f"unknown densifier {name!r}: not in configs/densifier ({group_options('densifier')}) nor at {path}"
        )
    node = OmegaConf.load(path)
    if not isinstance(node, DictConfig):
        raise ValueError(f"{path}: not a densifier config (a YAML mapping)")
    bases = [d for d in node.pop("defaults", []) if isinstance(d, str) and d != "_self_"]
    base = compose_option("densifier", bases[0]) if bases else OmegaConf.create()
    moved = sorted(set(node) & set(MOVED_GP_SETTINGS))
    if moved and str(node.get("_target_") or base.get("_target_", "")).endswith("GPDensifier"):
        where = ", ".join(f"{k} -> {MOVED_GP_SETTINGS[k]}" for k in moved)
        raise ValueError(
            f"{path}: written by an older fusionnet whose GP settings had other names; move {where} (or refit)"
        )
    OmegaConf.set_struct(base, False)  # the fit may add settings its base leaves at their defaults
    out = OmegaConf.merge(base, node)
    assert isinstance(out, DictConfig)
    return out


def hydra_choice(cfg: DictConfig, group: str) -> str | None:
    """Which option of ``group`` a composed config used: from its ``hydra`` node (compose with
    ``return_hydra_config=True``) or from the running Hydra app; None when neither says."""
    from hydra.core.hydra_config import HydraConfig

    node = OmegaConf.select(cfg, f"hydra.runtime.choices.{group}")
    if node is not None:
        return str(node)
    if HydraConfig.initialized():
        choice = HydraConfig.get().runtime.choices.get(group)
        return None if choice is None else str(choice)
    return None
