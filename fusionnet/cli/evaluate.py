"""Where the evaluation's configuration becomes objects. ``evaluate(cfg)`` instantiates the task the
data config names, builds its parts (:func:`parts_from_config`) and runs it: the tasks receive an
:class:`~fusionnet.eval.parts.EvalParts` (the densifiers, methods, data and trained detectors, each
built when a task asks for it) and their own settings as constructor arguments (``configs/data/*.yaml``'s
``task`` nodes). Nothing below the CLI receives ``cfg``."""

from __future__ import annotations

from pathlib import Path
from typing import cast

import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from fusionnet.cli.compose import compose_option, densifier_config, hydra_choice
from fusionnet.cli.training import head_densifier, load_or_train_detectors
from fusionnet.config import build
from fusionnet.data.holdout import KeepEvery
from fusionnet.data.sim.simulate import SCENE_VERSION
from fusionnet.densify.cache import DensifiedCache, run_densifier
from fusionnet.eval.online_methods import ProbabilisticFusion
from fusionnet.eval.parts import EvalParts
from fusionnet.eval.tasks.common import Log
from fusionnet.fsd.fusion_model import SHIPPED, TERMS
from fusionnet.fsd.selfsup import FEATURES_VERSION
from fusionnet.train.detectors import NOT_TRAINING, Detectors
from fusionnet.train.fusion import fit_fusion, load_or_fit_fusion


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


def parts_from_config(cfg: DictConfig) -> EvalParts:
    """The :class:`EvalParts` of a composed ``configs/eval.yaml``."""

    def detectors(log: Log, head_inputs: list | None = None) -> Detectors:
        c = cfg if head_inputs is None else OmegaConf.merge(cfg, {"model": {"ablation": head_inputs}})
        return load_or_train_detectors(cast(DictConfig, c), log)

    return EvalParts(
        densifiers=lambda: build_densifiers(cfg),
        densifier_chosen=cfg.get("densifier") is not None,
        densifier=lambda name, overrides=(): instantiate(densifier_config(name, tuple(overrides))),
        methods=lambda: build_methods(cfg),
        detectors=detectors,
        head_densifier=lambda: head_densifier(cfg),
        scenes=lambda: instantiate(cfg.data.scenes),
        fusion=lambda scenes, method, log: fusion_model(cfg, scenes, method, log),
        source=lambda: build(cfg.data.source, "data.source"),
        dataset_frames=lambda name, per_scenario: dataset_frames(cfg, name, per_scenario),
        config=cast(dict, OmegaConf.to_container(cfg, resolve=False)),
    )


def densifier_configs(cfg: DictConfig) -> dict[str, DictConfig]:
    """Name -> config node of the densifiers to evaluate: the one chosen with ``densifier=<name>``
    (named after its config file, or ``densifier_name``), else every entry of ``densifiers``: a
    ``configs/densifier/`` option, a config in the user config folder, or a YAML path (named by its
    stem): :func:`fusionnet.cli.compose.densifier_config`."""
    if cfg.get("densifier") is not None:
        name = cfg.get("densifier_name") or hydra_choice(cfg, "densifier")
        if not name:
            raise ValueError(
                "cannot tell which densifier config was chosen: set densifier_name=<name> (or compose "
                "with return_hydra_config=True)"
            )
        return {str(name): cfg.densifier}
    return {Path(str(n)).stem if str(n).endswith((".yaml", ".yml")) else str(n): densifier_config(str(n))
            for n in cfg.densifiers}  # fmt: skip


def build_densifiers(cfg: DictConfig) -> dict:
    """Name -> instantiated densifier module."""
    return {n: instantiate(c) for n, c in densifier_configs(cfg).items()}


def build_methods(cfg: DictConfig) -> dict:
    """Name -> free-space method object, one per entry of the ``method`` config group."""
    return {str(n): instantiate(node) for n, node in (cfg.get("method") or {}).items()}


def fusion_parts(cfg: DictConfig, scenes, method: ProbabilisticFusion) -> dict:
    """What the probabilistic fusion's fit reads (hashed into its cache key)."""
    return {
        "online": method.settings(),
        "densifier": OmegaConf.to_container(compose_option("densifier", method.densifier), resolve=True),
        "tau": method.tau,
        "renderings": {
            k: v
            for k, v in cast(dict, OmegaConf.to_container(cfg.data.scenes, resolve=True)).items()
            if k not in NOT_TRAINING
        }
        | {"train_scenarios": list(scenes.train_scenarios)},
        "scenes": SCENE_VERSION,
        "terms": list(TERMS),
        "features": FEATURES_VERSION,
    }


def fusion_model(cfg: DictConfig, scenes, method: ProbabilisticFusion, log: Log) -> dict:
    """The probabilistic fusion's weights, fitted on the training rendering (``data.train_seed``)
    with the online pipeline and its depth densifier, cached under ``eval.detectors.cache_dir``
    (keyed by what the fit reads: not the test rendering); the package's weights when they were
    fitted under the same key and ``eval.detectors.pretrained`` is on."""
    d = cfg.data
    parts = fusion_parts(cfg, scenes, method)

    def fit():
        name = method.densifier
        module = instantiate(compose_option("densifier", name))
        cache = DensifiedCache(cfg.model.cache_dir, [name]) if cfg.model.get("cache_densified") else None
        seqs = [
            (scenes.scenario_frames(s, d.train_seed), scenes.sweeps(s, d.train_seed)) for s in scenes.train_scenarios
        ]

        def depth_of(f):
            out = run_densifier(module, f.grey, f.sparse, cache, name)
            return out.depth, out.variance, out.noise_var

        return fit_fusion(seqs, method.make_online, depth_of, method.tau)

    shipped = SHIPPED if cfg.eval.detectors.get("pretrained", True) else None
    return load_or_fit_fusion(cfg.eval.detectors.cache_dir, parts, fit, log, shipped)


def dataset_frames(cfg: DictConfig, name: str, per_scenario: int) -> tuple[list, KeepEvery]:
    """Frames and hold-out protocol of one data option (``scenarios``: ``per_scenario`` frames of
    each scored scenario's test rendering, every other ring held out)."""

    if name == "scenarios":
        scenes = instantiate(cfg.data.scenes)
        scenes.prepare_data()
        frames = []
        for s in cfg.data.scenarios:
            fs = scenes.scenario_frames(s, cfg.data.test_seed)
            frames += [fs[i] for i in np.linspace(0, len(fs) - 1, per_scenario).round().astype(int)]
        return frames, KeepEvery(2)
    d = compose_option("data", name)
    # one split per frame everywhere (a leave-one-ring-out protocol would run every variant 16-32 times)
    return build(d.source, "data.source").frames(), KeepEvery(int(d.keep_every))
