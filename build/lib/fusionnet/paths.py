"""Where the project, its configs and the shared data live; registers OmegaConf resolvers."""

from __future__ import annotations

import os
from pathlib import Path

from omegaconf import OmegaConf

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
