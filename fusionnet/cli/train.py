"""``fusionnet-train``: train the learned free-space head on the scenarios (Hydra + Lightning).

Examples: ``fusionnet-train``, ``fusionnet-train experiment=head_depth_only``, ``fusionnet-train
trainer=ddp``, ``fusionnet-train ckpt_path=<run>/checkpoints/last.ckpt`` (resume).
"""

from __future__ import annotations

import sys

import hydra
from omegaconf import DictConfig

from fusionnet.cli.errors import check_command_line, remove_if_unfinished, run_reporting_user_errors
from fusionnet.cli.quiet import quiet_lightning
from fusionnet.config import CONFIG_DIR, register_resolvers, resolve_threads


@hydra.main(version_base="1.3", config_path=str(CONFIG_DIR), config_name="train")
def app(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig

    def job():  # torch, Lightning and the package are imported here: --help and a bad override need neither
        import torch

        from fusionnet.cli.training import train
        from fusionnet.threads import keep_freed_memory

        torch.set_num_threads(resolve_threads(cfg.threads))
        keep_freed_memory(cfg.get("keep_freed_memory", True))
        quiet_lightning()
        return train(cfg, HydraConfig.get().runtime.output_dir)

    out_dir = HydraConfig.get().runtime.output_dir
    run_reporting_user_errors("fusionnet-train", job, cleanup=lambda: remove_if_unfinished(out_dir))


def main() -> None:
    """The console entry point: the command line's overrides checked (one line, exit 2), then the app."""
    check_command_line("fusionnet-train", "train", sys.argv[1:])
    app()


register_resolvers()

if __name__ == "__main__":
    main()
