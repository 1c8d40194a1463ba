"""One builder for the Hydra commands (``fusionnet-eval``, ``-train``, ``-densify``, ``-simulate``, ``-fit``,
``-project``): the command line's overrides checked first (one line, exit 2), then Hydra composes the
config and the job runs under :func:`fusionnet.cli.errors.run_reporting_user_errors`. torch and the
package are imported only inside the job, so ``--help`` and a bad override need neither."""

from __future__ import annotations

import sys
from collections.abc import Callable

import hydra
from omegaconf import DictConfig

from fusionnet.cli.errors import check_command_line, remove_if_unfinished, run_reporting_user_errors
from fusionnet.config import CONFIG_DIR, register_resolvers, resolve_threads


def run(cfg: DictConfig, job, out_dir: str, torch_threads: bool, lightning_banners: bool | None, check=None):
    """The job of :func:`hydra_command`: ``check(cfg)`` and the thread setting first (a mistake is one
    line before torch is imported), then torch and Lightning set up (imported here, not for ``--help``)."""
    if check is not None:
        check(cfg)
    if torch_threads:
        threads = resolve_threads(cfg.threads)
        import torch

        from fusionnet.threads import keep_freed_memory

        torch.set_num_threads(threads)
        keep_freed_memory(cfg.get("keep_freed_memory", True))
    if lightning_banners is not None:
        from fusionnet.cli.quiet import quiet_lightning

        quiet_lightning(banners=lightning_banners)
    return job(cfg, out_dir)


def _threads(cfg: DictConfig) -> None:
    if cfg.threads != "auto":  # "auto" measures the machine's load: at start, not here
        resolve_threads(cfg.threads)


def hydra_command(
    prog: str,
    config_name: str,
    job: Callable[[DictConfig, str], object],
    *,
    torch_threads: bool = True,
    lightning_banners: bool | None = None,
    remove_unfinished: bool = False,
    check: Callable[[DictConfig], object] | None = None,
) -> Callable[[], None]:
    """The console entry point of ``prog``: ``job(cfg, output_dir)`` on ``configs/<config_name>.yaml``
    plus the command line's overrides.

    ``torch_threads``: set torch's threads from ``cfg.threads`` and the allocator's
    ``keep_freed_memory`` first; ``lightning_banners``: quiet Lightning (``False`` also drops its
    per-fit banners; ``None`` leaves it alone); ``remove_unfinished``: a failed or interrupted job
    removes the run folder it was writing (:func:`fusionnet.cli.errors.remove_if_unfinished`);
    ``check(cfg)``: the command's own settings checked before anything heavy is imported."""
    register_resolvers()

    def app(cfg: DictConfig) -> None:
        from hydra.core.hydra_config import HydraConfig

        out_dir = HydraConfig.get().runtime.output_dir

        cleanup = (lambda: remove_if_unfinished(out_dir)) if remove_unfinished else None
        setup = (torch_threads, lightning_banners, check)
        run_reporting_user_errors(prog, run, cfg, job, out_dir, *setup, cleanup=cleanup)

    app.__module__ = f"fusionnet.cli.{config_name}"  # Hydra's job name (its log file, --help): the config's
    hydra_app = hydra.main(version_base="1.3", config_path=str(CONFIG_DIR), config_name=config_name)(app)

    checks = [c for c in (_threads if torch_threads else None, check) if c is not None]

    def main() -> None:
        check_command_line(prog, config_name, sys.argv[1:], checks)
        hydra_app()

    main.__doc__ = f"The ``{prog}`` console entry point (configs/{config_name}.yaml)."
    return main
