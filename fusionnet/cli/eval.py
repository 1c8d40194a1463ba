"""``fusionnet-eval``: the evaluation task of the chosen data config (default: every method on the six
scenarios, paper Table 1 and more); writes ``results.json``, ``results.md`` and ``figures/``."""

from __future__ import annotations

import sys

import hydra
from omegaconf import DictConfig

from fusionnet.cli.errors import check_command_line, remove_if_unfinished, run_reporting_user_errors
from fusionnet.cli.quiet import quiet_lightning
from fusionnet.config import CONFIG_DIR, register_resolvers, resolve_threads


@hydra.main(version_base="1.3", config_path=str(CONFIG_DIR), config_name="eval")
def app(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig

    def job():  # torch and the package are imported here: --help and a bad override need neither
        import torch

        from fusionnet.cli.evaluate import evaluate
        from fusionnet.threads import keep_freed_memory

        torch.set_num_threads(resolve_threads(cfg.threads))
        keep_freed_memory(cfg.get("keep_freed_memory", True))
        quiet_lightning(banners=False)
        return evaluate(cfg, HydraConfig.get().runtime.output_dir)

    out_dir = HydraConfig.get().runtime.output_dir
    run_reporting_user_errors("fusionnet-eval", job, cleanup=lambda: remove_if_unfinished(out_dir))


def main() -> None:
    """The console entry point: the command line's overrides checked (one line, exit 2), then the app."""
    check_command_line("fusionnet-eval", "eval", sys.argv[1:])
    app()


register_resolvers()

if __name__ == "__main__":
    main()
