"""The training step of the evaluation, cached: the HOG + SVM and the learned heads are trained once
per (configuration, data) and saved (``svm.npz``, ``heads/<inputs>.ckpt``); later evaluations with
the same settings load them instead of training (``eval.detectors.reuse``)."""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

import fusionnet
from fusionnet.config import compose_option
from fusionnet.data.sim.scenarios import SCENARIOS
from fusionnet.data.sim.simulate import SCENE_VERSION
from fusionnet.fsd.svm import HOGSVMDetector
from fusionnet.train.heads import head_densifier, load_head, train_head
from fusionnet.train.svm import train_svm


@dataclass
class Detectors:
    """Trained image-side detectors: the HOG + SVM (or None), the learned heads by name, and the
    densifier whose output the heads take."""

    svm: HOGSVMDetector | None = None
    heads: dict = field(default_factory=dict)
    head_densifier: str | None = None


def _plain(node) -> Any:
    return OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else node


SHIPPED_DETECTORS = Path(fusionnet.__file__).resolve().parent / "fsd" / "weights" / "detectors"
"""The detectors shipped in the package (``svm.npz``, ``heads/*.ckpt``, ``config.json`` with their
key): the default configuration's, trained on the built-in training rendering by
``scripts/export_weights.py``."""
CACHE_KEYS = ("cache_densified", "cache_dir")  # where inputs are kept, not what is trained
NOT_TRAINING = ("_target_", "scenarios", "test_seed", "cache_dir", "num_workers")
"""Data settings the detectors do not depend on: a sweep over scored scenarios, test seeds or
densifiers reuses one set (they train on ``train_scenarios``' training renderings)."""


def _model_settings(model: DictConfig) -> dict:
    return {k: v for k, v in _plain(model).items() if k not in CACHE_KEYS}


def detector_key(cfg: DictConfig) -> str:
    """A hash of everything the trained detectors depend on: the training data (scenarios, size,
    seeds, rig), the SVM, head, trainer and heads' densifier settings, the seed and the version."""
    dm = {k: v for k, v in _plain(cfg.data.datamodule).items() if k not in NOT_TRAINING}
    if dm.get("val_seed") is None:  # the heads' model selection then uses the test rendering
        dm["test_seed"] = cfg.data.datamodule.test_seed
    dm["train_scenarios"] = dm.get("train_scenarios") or sorted(SCENARIOS)
    parts = {
        "version": fusionnet.__version__,
        "scenes": SCENE_VERSION,
        "training": "heads on one thread, own crops",  # weights independent of threads and order (train_head)
        "seed": cfg.seed,
        "datamodule": dm,
        "svm": _plain(cfg.fsd.svm),
        "model": _model_settings(cfg.model) if cfg.model.enabled else None,
        "trainer": _plain(cfg.trainer) if cfg.model.enabled else None,
        "head_densifier": _plain(compose_option("densifier", cfg.model.densifier)) if cfg.model.enabled else None,
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _train_into(cfg: DictConfig, datamodule, folder: Path, log) -> None:
    """Train the SVM and every head of ``cfg.model.ablation`` into ``folder``, one after the other
    (each head on one thread from its own seed and crops: its weights do not depend on the others)."""
    t0 = time.perf_counter()
    svm = train_svm(cfg.fsd.svm, datamodule.frames_of(datamodule.train_seed), cfg.seed)
    svm.save(folder / "svm.npz")
    log(
        f"SVM: C={svm.best_params_['C']}, gamma={svm.best_params_['gamma']}, {svm.folds}-fold CV accuracy "
        f"{svm.cv_score_:.3f} on {svm.n_train_} patches ({time.perf_counter() - t0:.0f} s)"
    )
    if not cfg.model.enabled:
        return
    datamodule.densifier = head_densifier(cfg)
    (folder / "heads").mkdir(exist_ok=True)
    for inputs in cfg.model.ablation:
        log(_train_one(cfg, datamodule, [str(i) for i in inputs], folder))


def _train_one(cfg: DictConfig, datamodule, inputs: list[str], folder: Path) -> str:
    """Train one head, keep its best validation epoch in ``folder/heads/<inputs>.ckpt``; the log line."""
    t1 = time.perf_counter()
    name = "+".join(inputs)
    module, trainer = train_head(
        cfg, datamodule, inputs, folder / "runs" / name,
        enable_progress_bar=sys.stderr.isatty(), enable_model_summary=False,
    )  # fmt: skip
    best = trainer.checkpoint_callback.best_model_path
    if best:  # model selection on the validation rendering: the epoch with the lowest val/loss
        module.load_state_dict(torch.load(best, map_location="cpu", weights_only=True)["state_dict"])
    trainer.save_checkpoint(folder / "heads" / f"{name}.ckpt", weights_only=True)
    score = trainer.checkpoint_callback.best_model_score
    return (
        f"head:{name} trained ({trainer.current_epoch} epochs, best val/loss "
        f"{float(score) if score is not None else float('nan'):.3f}, {time.perf_counter() - t1:.0f} s)"
    )


def load_detectors(folder: str | Path, cfg: DictConfig) -> Detectors:
    """The detectors saved in ``folder`` (``svm.npz``, ``heads/*.ckpt``), loaded without running code."""
    folder = Path(folder)
    svm = HOGSVMDetector.load(folder / "svm.npz")
    heads = {}
    if cfg.model.enabled:
        for inputs in cfg.model.ablation:
            h = load_head(folder / "heads" / f"{'+'.join(inputs)}.ckpt")
            heads[h.name] = h
    return Detectors(svm, heads, cfg.model.densifier if heads else None)


def saved_key(folder: str | Path) -> str | None:
    """The key a detectors folder was trained under (its ``config.json``), None if it has none."""
    try:
        return json.loads((Path(folder) / "config.json").read_text()).get("key")
    except (OSError, ValueError, AttributeError):
        return None


def load_or_train_detectors(cfg: DictConfig, log=print) -> Detectors:
    """Load the detectors for ``cfg`` from ``eval.detectors.dir`` (a folder you trained before), or
    from the cache ``eval.detectors.cache_dir/<key>``, or the package's (:data:`SHIPPED_DETECTORS`)
    when they were trained under the same key (``eval.detectors.pretrained``), training them into
    the cache first otherwise (or when ``eval.detectors.reuse=false``). Training writes into a
    temporary folder renamed into place, so an interrupted run never leaves a half-written entry."""
    d = cfg.eval.detectors
    if d.get("dir"):
        log(f"detectors loaded from {d.dir}")
        return load_detectors(d.dir, cfg)
    folder = Path(d.cache_dir) / detector_key(cfg)
    if folder.is_dir() and d.reuse:
        log(f"detectors reused from {folder} (same configuration and training data)")
        return load_detectors(folder, cfg)
    if d.reuse and d.get("pretrained", True) and saved_key(SHIPPED_DETECTORS) == folder.name:
        log(f"detectors: the package's, trained with these settings on the same training data ({SHIPPED_DETECTORS})")
        return load_detectors(SHIPPED_DETECTORS, cfg)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}-", dir=folder.parent))
    try:
        dm = instantiate(cfg.data.datamodule)
        dm.prepare_data()
        _train_into(cfg, dm, tmp, log)
        (tmp / "config.json").write_text(json.dumps({"key": folder.name, "config": _plain(cfg.model)}, indent=1))
        if folder.exists():
            shutil.rmtree(folder)
        tmp.rename(folder)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    log(f"detectors trained and cached in {folder}")
    return load_detectors(folder, cfg)
