"""Compare two evaluation runs' results (e.g. before and after a refactor): prints, per metric, how
many (scenario, method, region) rows differ and the largest differences; writes nothing.

Usage: python scripts/compare_results.py <old run dir> <new run dir> [--tol 1e-12]
Rows are keyed by (scenario or frame, method, region); a run from before rows had ``region`` has
its LiDAR-band rows in results_full.json (``band_rows``), which are read too.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

METRICS = ("accuracy", "precision", "tpr", "f1", "iou", "n_pixels", "mae", "rmse", "nll", "cov1", "cov2", "ause")


def load(run: Path) -> dict:
    rows = json.loads((run / "results.json").read_text())
    full = run / "results_full.json"
    extra = json.loads(full.read_text()) if full.is_file() else {}
    out = {}
    for r in rows + [dict(r, region="lidar_band") for r in extra.get("band_rows", [])]:
        out[(r.get("scenario", r.get("frame")), r["method"], r.get("region", "image"))] = r
    for r in extra.get("depth_rows", []):
        out[(r["scenario"], r["method"], "depth")] = r
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path)
    ap.add_argument("--tol", type=float, default=1e-12)
    a = ap.parse_args()
    old, new = load(a.old), load(a.new)
    common = sorted(set(old) & set(new), key=str)
    print(f"rows: old {len(old)}, new {len(new)}, common {len(common)}")
    print(f"only in old: {sorted(set(old) - set(new), key=str)[:10]}")
    print(f"only in new: {len(set(new) - set(old))} rows")
    diffs = []
    for k in common:
        for m in METRICS:
            x, y = old[k].get(m), new[k].get(m)
            if x is None or y is None or (isinstance(x, float) and math.isnan(x) and math.isnan(y)):
                continue
            if abs(x - y) > a.tol:
                diffs.append((abs(x - y), k, m, x, y))
    print(f"values differing by more than {a.tol}: {len(diffs)}")
    for d in sorted(diffs, reverse=True)[:20]:
        print("  ", d)


if __name__ == "__main__":
    main()
