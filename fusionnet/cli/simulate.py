"""``fusionnet-simulate``: write a built-in scenario as a sequence folder (Hydra entry point).

Usage: ``fusionnet-simulate scenario=<1-6> out=<dir> [frames=N] [seed=0] [width=1024 height=512]``
(``scenario=all`` writes the six into ``out/scenario<k>``).
"""

from __future__ import annotations

import sys

import hydra
from omegaconf import DictConfig

from fusionnet.cli.errors import check_command_line, run_reporting_user_errors
from fusionnet.config import CONFIG_DIR, register_resolvers


@hydra.main(version_base="1.3", config_path=str(CONFIG_DIR), config_name="simulate")
def app(cfg: DictConfig) -> None:
    from fusionnet.cli.simulate_scenes import simulate  # the renderer and torch: not for --help

    run_reporting_user_errors("fusionnet-simulate", simulate, cfg)


def main() -> None:
    """The console entry point: the command line's overrides checked (one line, exit 2), then the app."""
    check_command_line("fusionnet-simulate", "simulate", sys.argv[1:])
    app()


register_resolvers()

if __name__ == "__main__":
    main()
