"""Where the evaluation's configuration becomes objects. :func:`parts_from_config` is the only place
below the CLI that reads the composed configuration: the tasks receive an :class:`EvalParts` (the
densifiers, methods, data and trained detectors, each built when a task asks for it) and their own
settings as constructor arguments (``configs/data/*.yaml``'s ``task`` nodes), never ``cfg``."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from fusionnet.config import build, compose_option, densifier_config, hydra_choice
from fusionnet.data.sim.simulate import SCENE_VERSION
from fusionnet.densify.cache import DensifiedCache, run_densifier
from fusionnet.eval.online_methods import ProbabilisticFusion
from fusionnet.eval.tasks.common import Log
from fusionnet.fsd.fusion_model import SHIPPED, TERMS
from fusionnet.fsd.selfsup import FEATURES_VERSION
from fusionnet.train.detectors import NOT_TRAINING, Detectors, load_or_train_detectors
from fusionnet.train.fusion import fit_fusion, load_or_fit_fusion
from fusionnet.train.heads import head_densifier

HEADS_ONLY = ("val_seed", "extra_train_seeds", "batch_size", "crop", "val_stride")
"""Data settings only the learned heads read (the fusion fit reads the training rendering alone)."""


@dataclass
class EvalParts:
    """What an evaluation task works with, built from the configuration by :func:`parts_from_config`
    (or by hand, in a script or a test). Every member that costs something is a function called when
    the task needs it: a task that scores no learned method never trains one.

    Attributes:
        densifiers: the evaluated densifiers, name -> module.
        densifier_chosen: one densifier was chosen (``densifier=<name>``), not the ``densifiers`` list.
        densifier: ``densifier(name, overrides=())``: any densifier by name (a shipped option, with
            Hydra overrides such as ``densifier/mean=plane``; a user config or a YAML path).
        methods: the free-space methods, name -> object.
        detectors: ``detectors(log, head_inputs=None)``: the trained SVM and heads (loaded or trained;
            ``head_inputs`` replaces the configured head ablation, e.g. ``[["grey"]]``).
        head_densifier: the densifier whose output the learned heads take.
        datamodule: the built-in scenarios' data module.
        fusion: ``fusion(datamodule, method, log)``: the probabilistic fusion's fitted models.
        source: the data config's frame source (:mod:`fusionnet.data.sources`).
        dataset_frames: ``dataset_frames(name, per_scenario)``: frames, ``keep_every`` and protocol of
            a data option (``scenarios``: that many test frames per scenario).
        config: the run's configuration as plain data (written beside the results).
    """

    densifiers: Callable[[], dict] = dict
    densifier_chosen: bool = False
    densifier: Callable[..., Any] = lambda name, overrides=(): instantiate(densifier_config(name, tuple(overrides)))
    methods: Callable[[], dict] = dict
    detectors: Callable[..., Detectors] = lambda log, head_inputs=None: Detectors()
    head_densifier: Callable[[], Any] | None = None
    datamodule: Callable[[], Any] | None = None
    fusion: Callable[..., dict] | None = None
    source: Callable[[], Any] | None = None
    dataset_frames: Callable[[str, int], tuple[list, int, str]] | None = None
    config: dict = field(default_factory=dict)

    def need(self, name: str) -> Callable:
        """The member ``name``, or a ValueError saying this task needs it (a hand-built parts)."""
        value = getattr(self, name)
        if value is None:
            raise ValueError(f"this task needs EvalParts.{name} (None here)")
        return value


def parts_from_config(cfg: DictConfig) -> EvalParts:
    """The :class:`EvalParts` of a composed ``configs/eval.yaml``."""

    def detectors(log: Log, head_inputs: list | None = None) -> Detectors:
        c = cfg if head_inputs is None else OmegaConf.merge(cfg, {"model": {"ablation": head_inputs}})
        return load_or_train_detectors(cast(DictConfig, c), log)

    return EvalParts(
        densifiers=lambda: build_densifiers(cfg),
        densifier_chosen=cfg.get("densifier") is not None,
        methods=lambda: build_methods(cfg),
        detectors=detectors,
        head_densifier=lambda: head_densifier(cfg),
        datamodule=lambda: instantiate(cfg.data.datamodule),
        fusion=lambda dm, method, log: fusion_model(cfg, dm, method, log),
        source=lambda: build(cfg.data.source, "data.source"),
        dataset_frames=lambda name, per_scenario: dataset_frames(cfg, name, per_scenario),
        config=cast(dict, OmegaConf.to_container(cfg, resolve=False)),
    )


def densifier_configs(cfg: DictConfig) -> dict[str, DictConfig]:
    """Name -> config node of the densifiers to evaluate: the one chosen with ``densifier=<name>``
    (named after its config file, or ``densifier_name``), else every entry of ``densifiers``: a
    ``configs/densifier/`` option, a config in the user config folder, or a YAML path (named by its
    stem): :func:`fusionnet.config.densifier_config`."""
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


def fusion_parts(cfg: DictConfig, dm, method: ProbabilisticFusion) -> dict:
    """What the probabilistic fusion's fit reads (hashed into its cache key)."""
    return {
        "online": method.settings(),
        "densifier": OmegaConf.to_container(compose_option("densifier", method.densifier), resolve=True),
        "tau": method.tau,
        "datamodule": {
            k: v
            for k, v in cast(dict, OmegaConf.to_container(cfg.data.datamodule, resolve=True)).items()
            if k not in (*NOT_TRAINING, *HEADS_ONLY)
        }
        | {"train_scenarios": list(dm.train_scenarios)},
        "scenes": SCENE_VERSION,
        "terms": list(TERMS),
        "features": FEATURES_VERSION,
    }


def fusion_model(cfg: DictConfig, dm, method: ProbabilisticFusion, log: Log) -> dict:
    """The probabilistic fusion's weights, fitted on the training rendering (``data.train_seed``)
    with the online pipeline and its depth densifier, cached under ``eval.detectors.cache_dir``
    (keyed by what the fit reads: not the test rendering); the package's weights when they were
    fitted under the same key and ``eval.detectors.pretrained`` is on."""
    d = cfg.data
    parts = fusion_parts(cfg, dm, method)

    def fit():
        name = method.densifier
        module = instantiate(compose_option("densifier", name))
        cache = DensifiedCache(cfg.model.cache_dir, [name]) if cfg.model.get("cache_densified") else None
        seqs = [(dm.scenario_frames(s, d.train_seed), dm.sweeps(s, d.train_seed)) for s in dm.train_scenarios]
        return fit_fusion(
            seqs, method.make_online, lambda f: run_densifier(module, f.grey, f.sparse, cache, name)[:3], method.tau
        )

    shipped = SHIPPED if cfg.eval.detectors.get("pretrained", True) else None
    return load_or_fit_fusion(cfg.eval.detectors.cache_dir, parts, fit, log, shipped)


def dataset_frames(cfg: DictConfig, name: str, per_scenario: int) -> tuple[list, int, str]:
    """Frames and hold-out settings of one data option (``scenarios``: ``per_scenario`` frames of
    each scored scenario's test rendering, every other ring held out)."""
    if name == "scenarios":
        dm = instantiate(cfg.data.datamodule)
        dm.prepare_data()
        frames = []
        for s in cfg.data.scenarios:
            fs = dm.scenario_frames(s, cfg.data.test_seed)
            frames += [fs[i] for i in np.linspace(0, len(fs) - 1, per_scenario).round().astype(int)]
        return frames, 2, "every"
    d = compose_option("data", name)
    # one split per frame everywhere (a leave-one-ring-out protocol would run every variant 16-32 times)
    return build(d.source, "data.source").frames(), int(d.keep_every), "every"
