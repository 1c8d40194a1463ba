#!/usr/bin/env python
"""Hazard recall per hazard kind and region for the online rows (``fusion:probabilistic``,
``fusion:probabilistic-safe``, ``image_selfsup``), through :class:`fusionnet.Pipeline` (the same
probabilities as ``fusionnet-eval``'s rows; ``tests/pipeline/test_pipeline.py``).

A hazard instance counts in a frame and region when at least 10 of its pixels lie there; it is
detected when at least half of those are called not free (the evaluation's hazard recall).

    python scripts/analysis/hazard_kinds.py [--seeds 0 20 21] [--scenarios 6] [--out outputs/hazard_kinds.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[2]


def main(argv=None) -> int:
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    from fusionnet import Pipeline
    from fusionnet.config import CONFIG_DIR
    from fusionnet.data.sequence import Sequence
    from fusionnet.eval.regions import region_masks
    from fusionnet.geometry.lidar import VLP16

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 20, 21])
    ap.add_argument("--scenarios", type=int, nargs="+", default=[6])
    ap.add_argument("--out", type=Path, default=ROOT / "outputs" / "hazard_kinds.json")
    a = ap.parse_args(argv)
    torch.set_num_threads(2)
    counts: dict = defaultdict(lambda: [0, 0])
    for seed in a.seeds:
        with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
            cfg = compose("eval", overrides=[f"data.test_seed={seed}"])
        dm = instantiate(cfg.data.scenes)
        dm.prepare_data()
        for s in a.scenarios:
            frames, sweeps = dm.scenario_frames(s, seed), dm.sweeps(s, seed)
            manifest = Sequence(dm.sequence_dir(s, seed)).manifest
            kinds = {h["instance"]: h["kind"] for h in manifest.get("hazards", [])}
            f0 = frames[0]
            rows_fusion = (("fusion:probabilistic", "calibrated"), ("fusion:probabilistic-safe", "safe"))
            pipes = {r: Pipeline(f0.camera, f0.extrinsics, f0.h_l, f0.h_c, fusion=fz) for r, fz in rows_fusion}
            for f in frames:
                outs = {r: p.run(f, sweeps) for r, p in pipes.items()}  # the step picks the frame's sweeps
                outs["image_selfsup"] = outs["fusion:probabilistic"]
                regions = region_masks(f, VLP16, ("image", "blind_spot"))
                for inst in f.gt_instance.unique().tolist():
                    if inst == 0:
                        continue
                    px = f.gt_instance == inst
                    for reg, mask in regions.items():
                        m = px & mask
                        n = int(m.sum())
                        if n < 10:
                            continue
                        for row, o in outs.items():
                            free = o.p_image > 0.5 if row == "image_selfsup" else o.free
                            key = (seed, kinds.get(inst, "?"), reg, row)
                            counts[key][0] += 1
                            counts[key][1] += int(int((free & m).sum()) * 2 <= n)
        print(f"seed {seed} done", file=sys.stderr)
    print("| seed | kind | region | row | frames visible | detected | recall |")
    print("|---|---|---|---|---|---|---|")
    rows = []
    for (seed, kind, reg, row), (v, d) in sorted(counts.items()):
        print(f"| {seed} | {kind} | {reg} | {row} | {v} | {d} | {d / v:.2f} |")
        rows.append({"seed": seed, "kind": kind, "region": reg, "row": row, "visible": v, "detected": d})
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
