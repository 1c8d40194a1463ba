"""The work of ``fusionnet-simulate`` (:mod:`fusionnet.cli.simulate`): the configured scenarios rendered
into sequence folders, each with a preview."""

from __future__ import annotations

import os
import time
from pathlib import Path

from omegaconf import DictConfig

from fusionnet.cli.simulate import scenario_ids
from fusionnet.data.sequence import Sequence
from fusionnet.data.sim.simulate import simulate_sequence
from fusionnet.viz.figures import write_preview


def simulate(cfg: DictConfig) -> list[Path]:
    """Simulate the configured scenario(s) with the ``sensor`` rig; prints one line per sequence,
    writes each one's ``preview.png`` (middle frame) and returns their folders."""

    ids = scenario_ids(cfg)
    if not cfg.progress:  # progress=false: no bar even on a terminal (fusionnet.progress)
        os.environ["FUSIONNET_PROGRESS"] = "off"
    outs = []
    for sid in ids:
        out = Path(cfg.out) / f"scenario{sid}" if len(ids) > 1 else Path(cfg.out)
        t0 = time.perf_counter()
        rig = {k: cfg.sensor[k] for k in ("h_c", "h_l", "dx", "dy")}
        path = simulate_sequence(sid, out, cfg.frames, cfg.seed, cfg.width, cfg.height, cfg.dropout, cfg.lost_beam,
                                 rig=rig, overwrite=cfg.overwrite)  # fmt: skip
        seq = Sequence(path)
        write_preview(path / "preview.png", seq.load(len(seq) // 2))
        print(f"scenario {sid}: wrote {path} ({time.perf_counter() - t0:.1f} s), preview {path / 'preview.png'}")
        outs.append(path)
    return outs
