"""``fusionnet-report``: one table from a sweep's jobs.

    fusionnet-eval -m data.test_seed=0,20,21 'method=[lidar,fusion_probabilistic]' densifier=gp
    fusionnet-report outputs/eval-multirun/<date_time>          # writes report.md and report.json there
    fusionnet-report outputs/eval-multirun/<date_time> --region blind_spot

Per job (named by the overrides that differ between the jobs) and method: the pooled accuracy,
precision, TPR, F1, hazard recall and false free of one region, the F1 and false free as a
difference to the first job (``--baseline <job number or name>`` for another), and the depth rows
(mean over the job's scenarios); ``report.png`` plots F1, hazard recall and false free per method
and job. ``-`` marks a value that is undefined (no pixel called free has no precision). Jobs that
did not finish are listed. Exits 2 on a folder that is not a sweep.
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
    ap.add_argument("--baseline", help="the job the differences are taken against: its number or folder name")
    a = ap.parse_args(argv)
    if not a.sweep.is_dir():  # before the tables and the plot (and torch) load
        print(f"fusionnet-report: error: {a.sweep}: no such sweep folder", file=sys.stderr)
        return 2
    from fusionnet.data.partials import write_text_atomic
    from fusionnet.eval.multirun import DEPTH, SCORES, collect, job_labels, markdown, merged_tables, with_differences
    from fusionnet.viz.charts import score_bars

    try:
        jobs = collect(a.sweep)
        scores, depth = merged_tables(jobs, a.region)
        if not scores and not depth:
            raise ValueError(f"{a.sweep}: no job has finished (no results_full.json in its {len(jobs)} job folders)")
        unfinished = [j.name for j in jobs if j.rows is None]
        labels = job_labels(jobs)
        done = [j for j in jobs if j.rows is not None]
        pick = [j for j in done if a.baseline in (j.name, j.name.split("_", 1)[0])] if a.baseline else done[:1]
        if not pick:
            raise ValueError(f"--baseline {a.baseline!r} names no finished job of {a.sweep} "
                             f"(jobs: {', '.join(j.name for j in done)})")  # fmt: skip
        base = labels[pick[0].name]
        scores = with_differences(scores, base)
        text = [f"# Sweep {a.sweep.name}: {len(jobs) - len(unfinished)} of {len(jobs)} jobs finished", ""]
        text += [f"## Scores, region {a.region} (pooled over each job's scenarios; differences to `{base}`)", "",
                 markdown(scores, (*SCORES, "d_f1", "d_false_free")), ""]  # fmt: skip
        if depth:
            text += ["## Depth (mean over each job's scenarios)", "", markdown(depth, ("scenarios", *DEPTH)), ""]
        if unfinished:
            text += ["Unfinished jobs (no results): " + ", ".join(unfinished), ""]
        out = a.out or a.sweep
        out.mkdir(parents=True, exist_ok=True)
        names = [labels[j.name] for j in done]
        methods = list(dict.fromkeys(r["method"] for r in scores))
        plot = score_bars(out / "report.png", scores, names, ("f1", "hazard_recall", "false_free"), methods)
        text += [f"![F1, hazard recall and false free per method and job]({plot.name})", ""]
        md = "\n".join(text)
        write_text_atomic(out / "report.md", md)
        blob = {"region": a.region, "baseline": base, "scores": scores, "depth": depth, "unfinished": unfinished}
        write_text_atomic(out / "report.json", json.dumps(blob, indent=1))
    except (OSError, ValueError) as e:
        print(f"fusionnet-report: error: {e}", file=sys.stderr)
        return 2
    print(md)
    print(f"\nwrote {out / 'report.md'}, {out / 'report.json'} and {out / 'report.png'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
