"""``fusionnet-densify``: densify a whole dataset into ``<out>/<frame>.npz`` (float32 ``depth`` and
``variance``, image shape; ``variance`` is NaN for methods without one) through Lightning's
``predict``, so ``trainer.devices=N`` / ``trainer.num_nodes=M`` spread the frames over processes,
GPUs and machines. Each file records what wrote it (``densifier``: a hash of the densifier's
resolved config and the fusionnet version; ``input``: a hash of the frame's grey image and sparse
depth). Resumable: a frame whose file was written by the same densifier from the same input is
skipped; one written by another densifier or from other input is recomputed. Each file is written to
a temporary name and renamed into place, so an interrupted run never leaves a partial file."""

from __future__ import annotations

import sys

import hydra
from omegaconf import DictConfig

from fusionnet.cli.errors import check_command_line, run_reporting_user_errors
from fusionnet.config import CONFIG_DIR, register_resolvers, resolve_threads


@hydra.main(version_base="1.3", config_path=str(CONFIG_DIR), config_name="densify")
def app(cfg: DictConfig) -> None:
    def job():  # torch and the densifiers are imported here: --help and a bad override need neither
        import torch

        from fusionnet.cli.densify_dataset import densify_dataset
        from fusionnet.threads import keep_freed_memory

        torch.set_num_threads(resolve_threads(cfg.threads))
        keep_freed_memory(cfg.get("keep_freed_memory", True))
        return densify_dataset(cfg)

    run_reporting_user_errors("fusionnet-densify", job)


def main() -> None:
    """The console entry point: the command line's overrides checked (one line, exit 2), then the app."""
    check_command_line("fusionnet-densify", "densify", sys.argv[1:])
    app()


register_resolvers()

if __name__ == "__main__":
    main()
