"""What every evaluation task shares: logging with elapsed time and writing results atomically."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import fusionnet
from fusionnet.config import SOURCE_ROOT, SOURCE_TREE
from fusionnet.data.partials import write_text_atomic


class Log:
    """Progress lines prefixed with the seconds since the run started, printed and, given ``path``,
    appended to that file as well (the evaluation's ``eval.log`` beside its results)."""

    def __init__(self, path: str | Path | None = None):
        self.t0 = time.perf_counter()
        self.path = Path(path) if path is not None else None

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def __call__(self, msg: str) -> None:
        line = f"[{self.elapsed:7.1f}s] {msg}"
        print(line, flush=True)
        if self.path is not None:
            with open(self.path, "a") as f:
                f.write(line + "\n")


def provenance() -> dict:
    """What produced a run: the fusionnet version and, in a checkout, its commit (``+dirty`` when
    ``fusionnet/`` or ``configs/`` has uncommitted changes), read when the run writes its results."""
    out = {"fusionnet": fusionnet.__version__, "commit": None}
    if not SOURCE_TREE:
        return out
    try:
        git = ["git", "-C", str(SOURCE_ROOT)]
        head = subprocess.run([*git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=10)
        dirty = subprocess.run([*git, "status", "--porcelain", "--untracked-files=no", "--", "fusionnet", "configs"],
                               capture_output=True, text=True, timeout=10)  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return out
    if head.returncode == 0:
        out["commit"] = head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    return out


def write_results(out_dir: Path, rows: list[dict], md: str, full: dict | None = None) -> None:
    """``results.json`` (rows), ``results.md`` and optionally ``results_full.json``."""
    write_text_atomic(out_dir / "results.json", json.dumps(rows, indent=1))
    if full is not None:
        full = {**full, "provenance": provenance()}
        write_text_atomic(out_dir / "results_full.json", json.dumps(full, indent=1, default=str))
    write_text_atomic(out_dir / "results.md", md)
