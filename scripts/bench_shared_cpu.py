"""GP densifier time on a KITTI frame alone and beside one busy process, per thread count (1, 2, and
``auto``: the idle CPUs at start-up, fusionnet's default) and OpenMP wait policy (unset = libgomp's
default) (each configuration in a fresh process, since the policy is read at start-up).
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
from fusionnet.config import resolve_threads
n = resolve_threads(sys.argv[1] if sys.argv[1] == "auto" else int(sys.argv[1]))
torch.set_num_threads(n)
from fusionnet.config import shared_data_dir
from fusionnet.data.readers.kitti import read_kitti_object_frame
from fusionnet.data.holdout import ring_holdout
from fusionnet.geometry.lidar import estimate_rings
from hydra.utils import instantiate
from fusionnet.cli.compose import compose_option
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
print(json.dumps([sorted(ts)[len(ts) // 2], n]))
"""


def busy(stop):
    for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[k] = "1"  # one busy process = one busy core
    import numpy as np

    a = np.random.default_rng(0).random((400, 400))
    while not stop.is_set():
        a = a @ a
        a /= np.abs(a).max()


def run(threads, policy: str, repeats: int) -> tuple[float, int]:
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    if policy != "default":
        env["OMP_WAIT_POLICY"] = policy
    out = subprocess.run([sys.executable, "-c", CHILD, str(threads), str(repeats)], env=env,
                         capture_output=True, text=True, check=True)  # fmt: skip
    ms, n = json.loads(out.stdout.strip().splitlines()[-1])
    return float(ms), int(n)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=15)
    a = ap.parse_args()
    rows = []
    for load in (False, True):
        stop = mp.Event()
        proc = None
        if load:
            proc = mp.Process(target=busy, args=(stop,), daemon=True)
            proc.start()
            time.sleep(1.0)
        for threads in (1, 2, "auto"):
            for policy in ("default", "ACTIVE", "PASSIVE"):
                ms, n = run(threads, policy, a.repeats)
                row = {"busy_neighbour": load, "threads": threads, "used": n, "omp_wait_policy": policy, "ms": ms}
                rows.append(row)
                print(f"busy={load!s:5} threads={threads} ({n}) OMP_WAIT_POLICY={policy:7s} {ms:8.1f} ms", flush=True)
        if proc is not None:
            stop.set()
            proc.join(5)
    quiet = {(r["threads"], r["omp_wait_policy"]): r["ms"] for r in rows if not r["busy_neighbour"]}
    used = {(r["threads"], r["omp_wait_policy"]): r["used"] for r in rows if not r["busy_neighbour"]}
    print("\n| threads | OMP_WAIT_POLICY | quiet ms | beside a busy process ms | slowdown |\n|---|---|---|---|---|")
    for r in rows:
        if r["busy_neighbour"]:
            key = (r["threads"], r["omp_wait_policy"])
            t = r["threads"] if r["threads"] != "auto" else f"auto ({used[key]} / {r['used']})"
            print(f"| {t} | {r['omp_wait_policy']} | {quiet[key]:.1f} | {r['ms']:.1f} | {r['ms'] / quiet[key]:.2f}x |")
    Path("outputs").mkdir(exist_ok=True)
    Path("outputs/bench_shared_cpu.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
