"""One table from a sweep (``fusionnet-eval -m ...``): every job's rows side by side, keyed by the
job's overrides.

A sweep folder holds one sub-folder per job (``<num>_<overrides>``, Hydra's ``hydra.sweep``); a job
that finished wrote ``results_full.json`` there (its rows, depth rows and config). :func:`collect`
reads them all (a job without results is listed as unfinished, not skipped silently);
:func:`merged_tables` gives, per job and method, the pooled scores (the ``all`` rows, or the only
scenario's when a job scored one) in one region, and the depth rows.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from fusionnet.eval.tables import fmt

SCORES = ("accuracy", "precision", "tpr", "f1", "hazard_recall", "false_free")
DEPTH = ("mae", "rmse", "cov1", "cov2", "ms")


@dataclass
class Job:
    """One job of a sweep: its folder name, its overrides, and its rows (None: unfinished)."""

    name: str
    overrides: list[str]
    rows: list[dict] | None = None
    depth_rows: list[dict] = field(default_factory=list)


def _overrides(job: Path) -> list[str]:
    f = job / ".hydra" / "overrides.yaml"
    if f.is_file():
        lines = [ln.strip() for ln in f.read_text(encoding="utf-8", errors="replace").splitlines()]
        return [ln[2:].strip().strip("'\"") for ln in lines if ln.startswith("- ")]
    return [job.name.split("_", 1)[1]] if "_" in job.name else []


def collect(sweep: str | Path) -> list[Job]:
    """The jobs of a sweep folder, in job-number order. A ValueError when the folder does not exist
    or holds no job folder; a job whose ``results_full.json`` is not a results file is a ValueError
    naming it."""
    sweep = Path(sweep)
    if not sweep.is_dir():
        raise ValueError(f"{sweep}: no such sweep folder")
    dirs = [d for d in sweep.iterdir() if d.is_dir() and not d.name.startswith(".")]
    if not dirs:
        raise ValueError(f"{sweep}: no job folders (a sweep folder of fusionnet-eval -m holds one per job)")

    def number(d: Path):
        head = d.name.split("_", 1)[0]
        return (int(head), d.name) if head.isdigit() else (1 << 30, d.name)

    jobs = []
    for d in sorted(dirs, key=number):
        job = Job(d.name, _overrides(d))
        f = d / "results_full.json"
        if f.is_file():
            try:
                data = json.loads(f.read_text(encoding="utf-8"))
                rows = data["rows"]
                if not isinstance(rows, list):
                    raise TypeError("rows is not a list")
            except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError) as e:
                raise ValueError(f"{f}: not a results file ({type(e).__name__}: {e})") from None
            job.rows, job.depth_rows = rows, list(data.get("depth_rows") or [])
        jobs.append(job)
    return jobs


def _pooled(rows: list[dict], region: str) -> dict[str, dict]:
    """method -> the pooled row of ``region`` (scenario ``all``, else the only scenario's)."""
    by_method: dict[str, dict] = {}
    for r in rows:
        if r.get("region", "image") == region:
            by_method.setdefault(r["method"], {})[r.get("scenario", r.get("frame"))] = r
    return {m: rs.get("all", next(iter(rs.values()))) for m, rs in by_method.items() if "all" in rs or len(rs) == 1}


def job_labels(jobs: list[Job]) -> dict[str, str]:
    """Each job's name in the report: the overrides that differ between the jobs (an override all
    jobs share, such as ``threads=1``, says nothing), else the job's folder name."""

    def split(o: str) -> tuple[str, str]:
        k, _, v = o.partition("=")
        return k, v

    values: dict[str, set] = {}
    for j in jobs:
        for o in j.overrides:
            k, v = split(o)
            values.setdefault(k, set()).add(v)
    shared = {k for k, vs in values.items() if len(vs) == 1 and all(any(split(o)[0] == k for o in j.overrides)
                                                                   for j in jobs)}  # fmt: skip
    if len(jobs) < 2:
        shared = set()
    return {j.name: " ".join(o for o in j.overrides if split(o)[0] not in shared) or j.name for j in jobs}


DIFFERENCES = ("f1", "false_free")
"""The scores the report also gives as a difference to the baseline job."""


def with_differences(rows: list[dict], baseline: str) -> list[dict]:
    """``rows`` with ``d_<score>`` (:data:`DIFFERENCES`): the row's score minus the baseline job's
    for the same method (absent where the baseline has no such row)."""
    base = {r["method"]: r for r in rows if r["job"] == baseline}
    out = []
    for r in rows:
        b = base.get(r["method"])
        extra = {f"d_{k}": r[k] - b[k] for k in DIFFERENCES if b is not None and k in r and k in b}
        out.append({**r, **extra})
    return out


def merged_tables(jobs: list[Job], region: str = "image") -> tuple[list[dict], list[dict]]:
    """(score rows, depth rows): one per (job, method), each with ``job`` (:func:`job_labels`) and
    the scores of :data:`SCORES` present in the job's pooled row; the depth rows the mean over the
    job's scenarios of :data:`DEPTH` (the evaluation scores depth per scenario)."""
    scores, depth = [], []
    labels = job_labels(jobs)
    for job in jobs:
        if job.rows is None:
            continue
        tag = labels[job.name]
        for method, r in sorted(_pooled(job.rows, region).items()):
            scores.append({"job": tag, "method": method, **{k: r[k] for k in SCORES if k in r}})
        by_method: dict[str, list[dict]] = {}
        for r in job.depth_rows:
            by_method.setdefault(r["method"], []).append(r)
        for method, rs in sorted(by_method.items()):
            mean = {k: sum(float(r[k]) for r in rs) / len(rs) for k in DEPTH if all(k in r for r in rs)}
            depth.append({"job": tag, "method": method, "scenarios": len(rs), **mean})
    return scores, depth


HEADERS = {"hazard_recall": "hazard recall", "false_free": "false free", "d_f1": "ΔF1 vs baseline",
           "d_false_free": "Δfalse free vs baseline"}  # fmt: skip


def cell(v, signed: bool = False) -> str:
    """A table cell: floats with 3 decimals (a sign for a difference), ``-`` where the value is
    undefined (NaN, or the row has none)."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{v:+.3f}" if signed and isinstance(v, float) else fmt(v)


def markdown(rows: list[dict], columns: tuple[str, ...]) -> str:
    """A markdown table of ``rows`` (job, method, then ``columns``; missing values blank)."""
    cols = [c for c in columns if any(c in r for r in rows)]
    out = ["| job | method | " + " | ".join(HEADERS.get(c, c) for c in cols) + " |", "|---|---|" + "---|" * len(cols)]
    for r in rows:
        vals = [cell(r.get(c), c.startswith("d_")) for c in cols]
        out.append(f"| {r['job']} | {r['method']} | " + " | ".join(vals) + " |")
    return "\n".join(out)
