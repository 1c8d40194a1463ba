"""Training from the composed configuration (built at the top, as lightning-hydra-template does):
the HOG + SVM and the learned heads (Lightning, on the scenario DataModule), ``fusionnet-train``'s
one head, and the evaluation's cached training step: the detectors are trained once per
(configuration, data) and saved (``svm.npz``, ``heads/<inputs>.ckpt``); later evaluations with the
same settings load them (``eval.detectors.reuse``), or the package's when the key matches."""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

import fusionnet
from fusionnet.cli.compose import compose_option
from fusionnet.cli.quiet import interruptible
from fusionnet.data.frame import Frame
from fusionnet.data.sim.scenarios import SCENARIOS
from fusionnet.data.sim.simulate import SCENE_VERSION
from fusionnet.densify.cache import CachedDensifier
from fusionnet.fsd.svm import HOGSVMDetector
from fusionnet.progress import lightning_callbacks
from fusionnet.threads import one_thread
from fusionnet.train.detectors import CACHE_KEYS, NOT_TRAINING, SHIPPED_DETECTORS, Detectors, saved_key
from fusionnet.train.heads import load_head


def train_svm(svm_cfg: DictConfig, frames: list[Frame], seed: int = 0) -> HOGSVMDetector:
    """Fit ``svm_cfg.detector`` (a ``HOGSVMDetector`` node) on ``svm_cfg.n_patches`` balanced patches
    of ``svm_cfg.train_frames`` frames drawn (seeded) from ``frames``."""
    if not frames:
        raise ValueError("no training frames for the SVM")
    rng = np.random.default_rng(seed)
    k = min(svm_cfg.train_frames, len(frames))
    pick = [frames[i] for i in sorted(rng.choice(len(frames), k, replace=False))]
    det = instantiate(svm_cfg.detector, seed=seed)
    return det.fit([f.grey for f in pick], [f.gt_free for f in pick], n_patches=svm_cfg.n_patches)


def head_densifier(cfg: DictConfig):
    """The densifier module that feeds the heads: ``configs/densifier/<model.densifier>.yaml``, its
    outputs kept across runs in ``model.cache_dir`` when ``model.cache_densified`` (the default)."""
    module = instantiate(compose_option("densifier", cfg.model.densifier))
    if not cfg.model.get("cache_densified", False):
        return module
    return CachedDensifier(module, cfg.model.cache_dir, str(cfg.model.densifier))


def make_trainer(cfg: DictConfig, out_dir: Path, **overrides) -> L.Trainer:
    """``cfg.trainer`` instantiated with the configured logger and a checkpoint callback."""
    logger = instantiate(cfg.logger, save_dir=str(out_dir)) if cfg.get("logger") else False
    ckpt = L.pytorch.callbacks.ModelCheckpoint(
        dirpath=str(out_dir / "checkpoints"), save_last=True, monitor="val/loss", mode="min"
    )
    callbacks = [ckpt, *lightning_callbacks("train head")]
    return instantiate(cfg.trainer, logger=logger, callbacks=callbacks, default_root_dir=str(out_dir), **overrides)


def check_checkpoint(path) -> None:
    """Refuse a checkpoint to resume from that is missing or does not load (``weights_only``: it
    cannot run code) in one line naming the file, before Lightning meets it."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"checkpoint to resume from not found: {p}")
    try:
        ckpt = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as e:  # UnpicklingError, RuntimeError (a zip that is not one), EOFError, ...
        first = (str(e).strip().splitlines() or [""])[0]
        raise ValueError(f"{p}: not a loadable checkpoint ({type(e).__name__}: {first})") from None
    if not isinstance(ckpt, dict) or "state_dict" not in ckpt:
        raise ValueError(f"{p}: not a Lightning checkpoint (no 'state_dict')")


def train_head(cfg: DictConfig, datamodule, inputs, out_dir: Path, ckpt_path=None, **trainer_overrides):
    """Fit one head on ``datamodule`` (seeded by ``cfg.seed``); returns ``(module, trainer)``.

    On the CPU the fit runs on one intra-op thread, so the weights do not depend on ``threads`` or on
    how busy the machine is (reductions split over threads round differently); the inputs are
    densified before, on every thread. The crops restart from their seed, so a head's weights do not
    depend on the heads trained before it (in this process or another)."""
    if ckpt_path is not None:
        check_checkpoint(ckpt_path)
    L.seed_everything(cfg.seed, workers=True)
    module = instantiate(cfg.model.module, inputs=[str(i) for i in inputs])
    trainer = make_trainer(cfg, Path(out_dir), **trainer_overrides)
    datamodule.setup("fit")
    if hasattr(datamodule.train_set, "restart"):  # the same crops whichever heads trained before
        datamodule.train_set.restart()
    with one_thread(trainer.strategy.root_device):
        interruptible(trainer, trainer.fit, module, datamodule=datamodule, ckpt_path=ckpt_path)
    module.eval()
    return module, trainer


def train(cfg: DictConfig, out_dir: str | Path | None = None) -> dict:
    """``fusionnet-train``: one head (``cfg.model.inputs``); returns checkpoint paths and final metrics."""
    out_dir = Path(out_dir or cfg.paths.output_dir)
    dm = instantiate(cfg.data.datamodule, densifier=head_densifier(cfg))
    dm.prepare_data()
    module, trainer = train_head(cfg, dm, cfg.model.inputs, out_dir, ckpt_path=cfg.get("ckpt_path"))
    cb = trainer.checkpoint_callback
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items()}
    if trainer.is_global_zero:
        print(f"{module.name}: {metrics}; best checkpoint {cb.best_model_path}; last {cb.last_model_path}")
    return {"best": cb.best_model_path, "last": cb.last_model_path, "metrics": metrics, "out_dir": str(out_dir)}


def _plain(node) -> Any:
    return OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else node


def _model_settings(model: DictConfig) -> dict:
    return {k: v for k, v in _plain(model).items() if k not in CACHE_KEYS}


def detector_key(cfg: DictConfig) -> str:
    """A hash of everything the trained detectors depend on: the training data (scenarios, size,
    seeds, rig), the SVM, head, trainer and heads' densifier settings, the seed and the version."""
    scenes = {k: v for k, v in _plain(cfg.data.scenes).items() if k not in NOT_TRAINING}
    heads = {k: v for k, v in _plain(cfg.data.datamodule).items() if k not in (*NOT_TRAINING, "scenes")}
    dm = {**scenes, **heads}  # the two nodes' settings as one mapping (as when they were one node)
    if dm.get("val_seed") is None:  # the heads' model selection then uses the test rendering
        dm["test_seed"] = cfg.data.scenes.test_seed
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
    scenes = datamodule.scenes
    svm = train_svm(cfg.fsd.svm, scenes.frames_of(scenes.train_seed), cfg.seed)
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
