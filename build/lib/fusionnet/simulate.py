"""``fusionnet-simulate``: write a built-in scenario as a sequence folder (Hydra entry point).

Usage: ``fusionnet-simulate scenario=<1-6> out=<dir> [frames=N] [seed=0] [width=1024 height=512]``
(``scenario=all`` writes the six into ``out/scenario<k>``).
"""

from __future__ import annotations

import time
from pathlib import Path

import hydra
from omegaconf import DictConfig

from fusionnet.paths import CONFIG_DIR, register_resolvers


def simulate(cfg: DictConfig) -> list[Path]:
    """Simulate the configured scenario(s); prints one line per sequence and returns their folders."""
    from fusionnet.data.simulate import simulate_sequence

    ids = list(range(1, 7)) if str(cfg.scenario) == "all" else [int(cfg.scenario)]
    outs = []
    for sid in ids:
        out = Path(cfg.out) / f"scenario{sid}" if len(ids) > 1 else Path(cfg.out)
        t0 = time.perf_counter()
        path = simulate_sequence(
            sid, out, cfg.frames, cfg.seed, cfg.width, cfg.height, cfg.dropout, cfg.lost_beam, progress=cfg.progress
        )
        print(f"scenario {sid}: wrote {path} ({time.perf_counter() - t0:.1f} s), preview {path / 'preview.png'}")
        outs.append(path)
    return outs


@hydra.main(version_base="1.3", config_path=str(CONFIG_DIR), config_name="simulate")
def main(cfg: DictConfig) -> None:
    simulate(cfg)


register_resolvers()

if __name__ == "__main__":
    main()
