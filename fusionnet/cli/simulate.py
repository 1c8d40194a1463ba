"""``fusionnet-simulate``: write a built-in scenario as a sequence folder (Hydra entry point).

Usage: ``fusionnet-simulate scenario=<1-6> out=<dir> [frames=N] [seed=0] [width=1024 height=512]``
(``scenario=all`` writes the six into ``out/scenario<k>``).
"""

from __future__ import annotations

from fusionnet.cli.hydra_command import hydra_command


def job(cfg, out_dir: str):
    from fusionnet.cli.simulate_scenes import simulate  # the renderer and torch: not for --help

    return simulate(cfg)


main = hydra_command("fusionnet-simulate", "simulate", job, torch_threads=False)

if __name__ == "__main__":
    main()
