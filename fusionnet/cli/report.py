"""``fusionnet-report``: one table from a sweep's jobs.

    fusionnet-eval -m data.test_seed=0,20,21 'method=[lidar,fusion_probabilistic]' densifier=gp
    fusionnet-report outputs/eval-multirun/<date_time>          # writes report.md and report.json there
    fusionnet-report outputs/eval-multirun/<date_time> --region blind_spot

Per job (named by its overrides) and method: the pooled accuracy, precision, TPR, F1, hazard recall
and false free of one region, and the depth rows (mean over the job's scenarios). Jobs that did
not finish are listed. Exits 2 on a folder that is not a sweep.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="fusionnet-report", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("sweep", type=Path, help="a sweep folder of fusionnet-eval -m")
    ap.add_argument("--region", default="image", choices=["image", "blind_spot", "lidar_band", "beyond"])
    ap.add_argument("--out", type=Path, help="folder for report.md / report.json (default: the sweep folder)")
    a = ap.parse_args(argv)
    from fusionnet.data.partials import write_text_atomic
    from fusionnet.eval.multirun import DEPTH, SCORES, collect, markdown, merged_tables

    try:
        jobs = collect(a.sweep)
        scores, depth = merged_tables(jobs, a.region)
        if not scores and not depth:
            raise ValueError(f"{a.sweep}: no job has finished (no results_full.json in its {len(jobs)} job folders)")
        unfinished = [j.name for j in jobs if j.rows is None]
        text = [f"# Sweep {a.sweep.name}: {len(jobs) - len(unfinished)} of {len(jobs)} jobs finished", ""]
        text += [f"## Scores, region {a.region} (pooled over each job's scenarios)", "", markdown(scores, SCORES), ""]
        if depth:
            text += ["## Depth (mean over each job's scenarios)", "", markdown(depth, ("scenarios", *DEPTH)), ""]
        if unfinished:
            text += ["Unfinished jobs (no results): " + ", ".join(unfinished), ""]
        out = a.out or a.sweep
        out.mkdir(parents=True, exist_ok=True)
        md = "\n".join(text)
        write_text_atomic(out / "report.md", md)
        blob = {"region": a.region, "scores": scores, "depth": depth, "unfinished": unfinished}
        write_text_atomic(out / "report.json", json.dumps(blob, indent=1))
    except (OSError, ValueError) as e:
        print(f"fusionnet-report: error: {e}", file=sys.stderr)
        return 2
    print(md)
    print(f"\nwrote {out / 'report.md'} and {out / 'report.json'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
