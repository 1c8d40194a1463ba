#!/usr/bin/env python
"""Benchmark the scenario simulator: ms per camera frame and per LiDAR sweep, per scenario.

Usage: python scripts/bench_simulator.py [--width 1024 --height 512] [--repeats 3] [--threads 2]
       [--out outputs/bench_simulator.json]
Prints a Markdown table and writes JSON. Target: <= 300 ms for one 1024 x 512 frame plus one sweep.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    from fusionnet.data.sim.scenarios import get_scenario
    from fusionnet.data.sim.simulator import Rig, Simulator
    from fusionnet.geometry import EquirectangularCamera

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--width", type=int, default=1024)
    ap.add_argument("--height", type=int, default=512)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default=str(ROOT / "outputs" / "bench_simulator.json"))
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    rows = []
    for sid in range(1, 7):
        sim = Simulator(get_scenario(sid), Rig(camera=EquirectangularCamera(a.width, a.height)))
        sim.render_camera(1.0), sim.scan_lidar(1.0)  # warm-up
        cam_ms, lid_ms = [], []
        for k in range(a.repeats):
            t = 2.0 + k
            t0 = time.perf_counter()
            sim.render_camera(t)
            t1 = time.perf_counter()
            sim.scan_lidar(t)
            t2 = time.perf_counter()
            cam_ms.append((t1 - t0) * 1e3)
            lid_ms.append((t2 - t1) * 1e3)
        c, li = statistics.median(cam_ms), statistics.median(lid_ms)
        rows.append({"scenario": sid, "camera_ms": c, "lidar_ms": li, "total_ms": c + li})
    print(
        f"| scenario | camera ms/frame | LiDAR ms/sweep | frame + sweep ms |  ({a.width}x{a.height}, "
        f"{a.threads} threads)\n|---|---|---|---|"
    )
    for r in rows:
        print(f"| {r['scenario']} | {r['camera_ms']:.0f} | {r['lidar_ms']:.0f} | {r['total_ms']:.0f} |")
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"width": a.width, "height": a.height, "threads": a.threads, "rows": rows}, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
