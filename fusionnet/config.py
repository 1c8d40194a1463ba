"""Where the project, its configs and the shared data live; OmegaConf resolvers; composing one
option of a config group (inside or outside a Hydra app)."""

from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

PROJECT_ROOT = Path(__file__).resolve().parent.parent
CONFIG_DIR = PROJECT_ROOT / "configs"


def shared_data_dir() -> Path:
    """``$FUSIONNET_DATA`` if set, else ``<project>/../shared/data``."""
    env = os.environ.get("FUSIONNET_DATA")
    return Path(env) if env else PROJECT_ROOT.parent / "shared" / "data"


def register_resolvers() -> None:
    """``${fusionnet.root:}`` and ``${fusionnet.data:}`` for the Hydra configs."""
    if not OmegaConf.has_resolver("fusionnet.root"):
        OmegaConf.register_new_resolver("fusionnet.root", lambda: str(PROJECT_ROOT))
    if not OmegaConf.has_resolver("fusionnet.data"):
        OmegaConf.register_new_resolver("fusionnet.data", lambda: str(shared_data_dir()))


register_resolvers()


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


def group_options(group: str) -> list[str]:
    """The option names of a config group (``configs/<group>/*.yaml``)."""
    return sorted(p.stem for p in (CONFIG_DIR / group).glob("*.yaml"))


def compose_option(group: str, name: str, primary: str = "eval") -> DictConfig:
    """The node ``configs/<group>/<name>.yaml`` composes to (nested groups and defaults lists applied
    by Hydra itself), as selected in the ``primary`` config.

    Raises:
        ValueError: unknown option (the message lists the known ones).
    """
    from hydra import compose

    if name not in group_options(group):
        raise ValueError(f"unknown {group} {name!r}; known: {group_options(group)}")
    with hydra_context():
        cfg = compose(primary, overrides=[f"{group}={name}"])
    return cfg[group]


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
