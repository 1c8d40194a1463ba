"""``fusionnet-simulate``: write a built-in scenario as a sequence folder (Hydra entry point).

Usage: ``fusionnet-simulate scenario=<1-6> out=<dir> [frames=N] [seed=0] [width=1024 height=512]``
(``scenario=all`` writes the six into ``out/scenario<k>``).
"""

from __future__ import annotations

from fusionnet.cli.hydra_command import hydra_command


def scenario_ids(cfg) -> list[int]:
    """The scenarios ``scenario=<1-6>`` or ``scenario=all`` names (checked before the renderer loads)."""
    if str(cfg.scenario) == "all":
        return list(range(1, 7))
    if isinstance(cfg.scenario, int) and not isinstance(cfg.scenario, bool) and 1 <= cfg.scenario <= 6:
        return [cfg.scenario]
    raise ValueError(f"scenario must be 1-6 or 'all', got {cfg.scenario!r}")


def job(cfg, out_dir: str):
    from fusionnet.cli.simulate_scenes import simulate  # the renderer and torch: not for --help

    return simulate(cfg)


main = hydra_command("fusionnet-simulate", "simulate", job, torch_threads=False, check=scenario_ids)

if __name__ == "__main__":
    main()
