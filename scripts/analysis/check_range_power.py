#!/usr/bin/env python
"""Check ``eval.interval_range_power`` on a set's *input* rings only: each frame is cut to its input
rings (``ring % keep_every == 0``, renumbered as a sensor of that many rings), the hold-out is run
inside them (1 in 2 as input), and the sensor GP's intervals are calibrated on the other frames
(rows ``:xcal``) with each power. The scored rings are never read. Prints pooled NLL and coverage
and per-frame (±1σ, ±2σ) coverage per power; writes JSON.

    python scripts/analysis/check_range_power.py [--data kitti_object] [--powers 0 1] [--out outputs/range_power.json]
"""

from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[2]


def main(argv=None) -> int:
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    from fusionnet.cli.compose import densifier_config
    from fusionnet.config import CONFIG_DIR
    from fusionnet.data.holdout import KeepEvery
    from fusionnet.eval.holdout.intervals import pooled
    from fusionnet.eval.holdout.task import RunIntervals, evaluate_holdout

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="kitti_object", help="a real-data config with 2 or more frames")
    ap.add_argument("--powers", type=float, nargs="+", default=[0.0, 1.0])
    ap.add_argument("--out", type=Path, default=ROOT / "outputs" / "range_power.json")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=[f"data={a.data}"])
    frames = instantiate(cfg.data.source).frames()
    if len(frames) < 2:
        raise SystemExit(f"{a.data}: {len(frames)} frame(s); the frame calibration needs 2 or more")
    keep = int(cfg.data.keep_every)
    inner = []
    for f in frames:
        m = (f.ring % keep) == 0
        g = copy.copy(f)
        g.points, g.ring = f.points[m], f.ring[m] // keep
        for attr in ("intensity", "times", "lidar_label"):
            v = getattr(f, attr, None)
            if v is not None and len(v) == len(f.points):
                setattr(g, attr, v[m])
        inner.append(g)
    gp = instantiate(densifier_config(str(cfg.data.sensor_gp)))
    out = {}
    for power in a.powers:
        adaptive = bool(cfg.eval.interval_adaptive)
        rows = evaluate_holdout(inner, {"gp": gp}, KeepEvery(2), a.data,
                                RunIntervals("frame", range_power=power, reference=adaptive))  # fmt: skip
        x = [r for r in rows if r["densifier"] == "gp" and r["intervals"] == "frame" and "error" not in r]
        p = pooled(x)
        per = [[round(r["cov1"], 3), round(r["cov2"], 3)] for r in x]
        out[str(power)] = {"nll": p["nll"], "cov1": p["cov1"], "cov2": p["cov2"], "per_frame": per}
        print(f"power {power:g}: pooled NLL {p['nll']:.3f}, cov1 {p['cov1']:.3f}, cov2 {p['cov2']:.3f}; "
              f"per frame (cov1, cov2) {per}", flush=True)  # fmt: skip
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps({"data": a.data, "sensor_gp": str(cfg.data.sensor_gp), "powers": out}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
