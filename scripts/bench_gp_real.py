"""Milliseconds per frame of densifier configs on the KITTI beam hold-out input (16 of 64 rings,
1216 x 352-class frames), median of ``--repeats`` after a warm-up, all in one process so the rows are
comparable; for the GP's time split, the fill of a ``mean: fill`` GP is timed on its own too.
Prints a table and writes outputs/bench_gp_real.json.

    python scripts/bench_gp_real.py [--densifiers gp gp_robust gp_kitti dct guided] [--repeats 15]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch
from hydra.utils import instantiate

from fusionnet.cli.compose import compose_option
from fusionnet.config import resolve_threads, shared_data_dir
from fusionnet.data.holdout import ring_holdout
from fusionnet.data.readers.kitti import read_kitti_object_frame
from fusionnet.geometry import estimate_rings
from fusionnet.threads import keep_freed_memory


def median_ms(fn, repeats: int) -> float:
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t0) * 1e3)
    return sorted(ts)[len(ts) // 2]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--densifiers", nargs="+", default=["gp", "gp_robust", "gp_kitti", "dct", "guided"])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--threads", default="2")
    ap.add_argument(
        "--no-keep-freed-memory", action="store_true", help="leave glibc's malloc defaults (see keep_freed_memory)"
    )
    a = ap.parse_args()
    kept = keep_freed_memory(not a.no_keep_freed_memory)
    n = resolve_threads(a.threads if a.threads == "auto" else int(a.threads))
    torch.set_num_threads(n)
    root = shared_data_dir() / "kitti_object_3frames/data/object/training"
    inputs = []
    for fid in ("000000", "000001", "000002"):
        f = read_kitti_object_frame(root, fid)
        f.ring = estimate_rings(f.points, 64, "scan")
        inputs.append((fid, f.grey[None, None], ring_holdout(f, 4).sparse[None, None]))
    rows = []
    with torch.inference_mode():
        for name in a.densifiers:
            mod = instantiate(compose_option("densifier", name))
            row = {"densifier": name, "threads": n, "keep_freed_memory": kept}
            for fid, g, s in inputs:
                row[fid] = round(median_ms(lambda mod=mod, g=g, s=s: mod(g, s), a.repeats), 1)
                if getattr(mod, "fill_prior", None) is not None:
                    row[f"{fid}_fill"] = round(median_ms(lambda mod=mod, g=g, s=s: mod.fill_prior(g, s), a.repeats), 1)
            rows.append(row)
    print(f"keep_freed_memory: {kept}")
    print(f"| densifier | ms 000000 / 000001 / 000002 ({n} threads) | of which the fill |\n|---|---|---|")
    for r in rows:
        fill = " / ".join(str(r[f"{k}_fill"]) for k in ("000000", "000001", "000002") if f"{k}_fill" in r)
        print(f"| {r['densifier']} | {r['000000']} / {r['000001']} / {r['000002']} | {fill} |")
    Path("outputs").mkdir(exist_ok=True)
    Path("outputs/bench_gp_real.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
