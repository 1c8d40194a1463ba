"""GP densifier time on a KITTI frame alone and beside one busy process, per thread count and
OpenMP wait policy (each configuration in a fresh process, since the policy is read at start-up).
Prints a table and writes outputs/bench_shared_cpu.json.

    python scripts/bench_shared_cpu.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import subprocess
import sys
import time
from pathlib import Path

CHILD = r"""
import json, sys, time, torch
torch.set_num_threads(int(sys.argv[1]))
from fusionnet.config import shared_data_dir
from fusionnet.data.kitti import read_kitti_object_frame
from fusionnet.data.holdout import ring_holdout
from fusionnet.geometry.lidar import estimate_rings
from hydra.utils import instantiate
from fusionnet.config import compose_option
f = read_kitti_object_frame(shared_data_dir() / "kitti_object_3frames/data/object/training", "000000")
f.ring = estimate_rings(f.points, 64, "scan")
sp = ring_holdout(f, 4)
gp = instantiate(compose_option("densifier", "gp"))
g, s = f.grey[None, None], sp.sparse[None, None]
with torch.inference_mode():
    gp(g, s)
    ts = []
    for _ in range(int(sys.argv[2])):
        t0 = time.perf_counter(); gp(g, s); ts.append((time.perf_counter() - t0) * 1e3)
print(json.dumps(sorted(ts)[len(ts) // 2]))
"""


def busy(stop):
    import numpy as np

    a = np.random.default_rng(0).random((400, 400))
    while not stop.is_set():
        a = a @ a
        a /= np.abs(a).max()


def run(threads: int, policy: str, repeats: int) -> float:
    env = {**os.environ, "OMP_WAIT_POLICY": policy}
    out = subprocess.run([sys.executable, "-c", CHILD, str(threads), str(repeats)], env=env,
                         capture_output=True, text=True, check=True)  # fmt: skip
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    rows = []
    for load in (False, True):
        stop = mp.Event()
        proc = None
        if load:
            proc = mp.Process(target=busy, args=(stop,), daemon=True)
            proc.start()
            time.sleep(1.0)
        for threads in (1, 2):
            for policy in ("ACTIVE", "PASSIVE"):
                ms = run(threads, policy, a.repeats)
                rows.append({"busy_neighbour": load, "threads": threads, "omp_wait_policy": policy, "ms": ms})
                print(f"busy={load!s:5} threads={threads} OMP_WAIT_POLICY={policy:7s} GP {ms:8.1f} ms", flush=True)
        if proc is not None:
            stop.set()
            proc.join(5)
    quiet = {(r["threads"], r["omp_wait_policy"]): r["ms"] for r in rows if not r["busy_neighbour"]}
    print("\n| threads | OMP_WAIT_POLICY | quiet ms | beside a busy process ms | slowdown |\n|---|---|---|---|---|")
    for r in rows:
        if r["busy_neighbour"]:
            q = quiet[(r["threads"], r["omp_wait_policy"])]
            print(f"| {r['threads']} | {r['omp_wait_policy']} | {q:.1f} | {r['ms']:.1f} | {r['ms'] / q:.2f}x |")
    Path("outputs").mkdir(exist_ok=True)
    Path("outputs/bench_shared_cpu.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
