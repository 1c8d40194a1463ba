"""``evaluate(cfg)``: instantiate the task the data config names, build its parts from the
configuration (:mod:`fusionnet.eval.parts`) and run it: below this, nothing receives ``cfg``."""

from __future__ import annotations

from pathlib import Path

import torch
from omegaconf import DictConfig

from fusionnet.config import build
from fusionnet.eval.parts import parts_from_config
from fusionnet.eval.tasks.common import Log


def evaluate(cfg: DictConfig, out_dir: str | Path | None = None) -> dict:
    """Run ``cfg.data.task`` (scenarios, real hold-out, road transfer, ...) into ``out_dir``.

    Returns the task's result dict (``rows``, ``runtime_s``, ``out_dir``, task-specific extras).
    """
    task = build_task(cfg)
    torch.manual_seed(cfg.seed)
    out_dir = Path(out_dir or cfg.paths.output_dir)
    (out_dir / "figures").mkdir(parents=True, exist_ok=True)
    log = Log(out_dir / "eval.log")
    log(f"torch threads: {torch.get_num_threads()} (threads={cfg.get('threads', 'auto')})")
    result = task.run(parts_from_config(cfg), out_dir, log)
    log(f"wrote {out_dir / 'results.json'} and {out_dir / 'results.md'} (total {log.elapsed:.1f} s)")
    return result


def build_task(cfg: DictConfig):
    """The task object of ``cfg.data.task``, its settings checked as it is built: a bad setting is the
    ValueError its constructor raised (not Hydra's wrapper of it)."""
    task_cfg = cfg.data.get("task")
    if task_cfg is None or "_target_" not in task_cfg:
        raise ValueError("the data config names no evaluation task (data.task._target_)")
    task = build(task_cfg, "data.task")
    if not callable(getattr(task, "run", None)):
        raise ValueError(f"data.task {task_cfg._target_!r} has no run(parts, out_dir, log) method")
    return task
