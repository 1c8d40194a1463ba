#!/usr/bin/env python
"""Soak :class:`fusionnet.Pipeline`: a long stream (the built-in scenarios' frames looped, times
continued) with the faults of docs/stream_faults.md injected at random (seeded), through one
pipeline that is never rebuilt. Prints per block of frames the resident memory (MB), the median /
p99 ms per frame, the faults and memory resets so far, and the fused accuracy / F1 / false-free rate
of the fault-free frames against those of the same frames in a clean pass; writes JSON.

The frames are a development rendering (``--seed``, default 5; never a reported test seed).

Usage: python scripts/soak_pipeline.py [--frames 3000] [--block 500] [--seed 5] [--fault-seed 0]
       [--p-fault 0.1] [--preset full|fast] [--scenarios 1 2 3 4 5 6] [--threads 2] [--out outputs/soak.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from datetime import UTC, datetime
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

from write_docs import commit, machine  # noqa: E402


def scenario_scenes(seed: int, scenarios: list[int]):
    """Each scenario's frames with the LiDAR-only sweeps before each (the rendering of ``seed``)."""
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    from fusionnet.config import CONFIG_DIR
    from fusionnet.data.sweeps import sweeps_for_frame

    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("eval")
    dm = instantiate(cfg.data.scenes)
    scenes = []
    for s in scenarios:
        frames, sweeps = dm.scenario_frames(s, seed), dm.sweeps(s, seed)
        scene, last = [], float("-inf")
        for f in frames:
            scene.append((f, [w for w in sweeps_for_frame(sweeps, last, f)[:-1] if w.frame is None]))
            last = f.lidar_time
        scenes.append(scene)
    return scenes


def line(row: dict) -> str:
    s, c = row["soak"], row["clean"]
    return (f"| {row['frames']} | {row['rss_mb']:.0f} | {row['heap_mb']:.0f} | "
            f"{row['median_ms']:.0f} / {row['p99_ms']:.0f} | "
            f"{row['faults']} | {row['resets']} | {s['accuracy']:.4f} / {s['f1']:.4f} / {s['false_free']:.4f} | "
            f"{c['accuracy']:.4f} / {c['f1']:.4f} / {c['false_free']:.4f} |")  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=3000)
    ap.add_argument("--block", type=int, default=500)
    ap.add_argument("--seed", type=int, default=5, help="the scenarios' rendering (a development seed)")
    ap.add_argument("--fault-seed", type=int, default=0)
    ap.add_argument("--p-fault", type=float, default=0.1)
    ap.add_argument("--preset", default="full", choices=["full", "fast"])
    ap.add_argument("--scenarios", type=int, nargs="+", default=[1, 2, 3, 4, 5, 6])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "outputs" / "soak.json")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    from fusionnet import Pipeline
    from fusionnet.eval.soak import soak
    from fusionnet.pipeline import preset

    scenes = scenario_scenes(a.seed, a.scenarios)
    f0 = scenes[0][0][0]

    def make():
        return Pipeline(f0.camera, f0.extrinsics, h_l=f0.h_l, h_c=f0.h_c, **preset(a.preset))

    print("| frames | RSS (MB) | C heap in use (MB) | ms median / p99 | faults | resets | fault-free frames: accuracy "
          "/ F1 / false free | same frames, clean pass |\n|---|---|---|---|---|---|---|---|", flush=True)  # fmt: skip
    result = soak(make, scenes, a.frames, a.fault_seed, a.p_fault, a.block, report=lambda r: print(line(r), flush=True))
    rows = result["rows"]
    growth = rows[-1]["rss_mb"] - rows[0]["rss_mb"]
    heap = rows[-1]["heap_mb"] - rows[0]["heap_mb"]
    p99 = rows[-1]["p99_ms"] / rows[0]["p99_ms"] - 1
    same, passes = result["identical_before_first_fault"], result["fault_free_passes"]
    print(f"\nRSS growth after the first block: {growth:+.1f} MB (C heap in use: {heap:+.1f} MB); p99 of the last "
          f"block vs the first: {p99:+.1%}; "
          f"frames equal to the clean pass before the first fault: {same}; in scene passes without a fault since "
          f"the scene's start (a relocalisation): {passes['equal']} of {passes['frames']}")  # fmt: skip
    result |= {"date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"), "machine": machine(), "commit": commit(),
               "threads": a.threads, "preset": a.preset, "rendering_seed": a.seed, "rss_growth_mb": growth,
               "heap_growth_mb": heap, "p99_change": p99}  # fmt: skip
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(result, indent=1))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
