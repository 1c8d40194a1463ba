"""Train the learned free-space head (SPEC §4 item 7) with Lightning on the scenario DataModule.

Inputs per pixel: grey, fused depth and log-variance (``model.inputs``) of the densifier named by
``model.densifier``. Training frames come from the training rendering of each scenario, validation
from the test rendering. Checkpoints and CSV logs go to the run directory; ``ckpt_path`` resumes.
"""

from __future__ import annotations

from pathlib import Path

import lightning as L
from hydra.utils import instantiate
from omegaconf import DictConfig

from fusionnet.config import compose_option
from fusionnet.densify.cache import CachedDensifier
from fusionnet.fsd.head import FSDModule
from fusionnet.threads import one_thread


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
    return instantiate(cfg.trainer, logger=logger, callbacks=[ckpt], default_root_dir=str(out_dir), **overrides)


def train_head(cfg: DictConfig, datamodule, inputs, out_dir: Path, ckpt_path=None, **trainer_overrides):
    """Fit one head on ``datamodule`` (seeded by ``cfg.seed``); returns ``(module, trainer)``.

    On the CPU the fit runs on one intra-op thread, so the weights do not depend on ``threads`` or on
    how busy the machine is (reductions split over threads round differently); the inputs are
    densified before, on every thread. The crops restart from their seed, so a head's weights do not
    depend on the heads trained before it (in this process or another)."""
    L.seed_everything(cfg.seed, workers=True)
    module = instantiate(cfg.model.module, inputs=[str(i) for i in inputs])
    trainer = make_trainer(cfg, Path(out_dir), **trainer_overrides)
    datamodule.setup("fit")
    if hasattr(datamodule.train_set, "restart"):  # the same crops whichever heads trained before
        datamodule.train_set.restart()
    with one_thread(trainer.strategy.root_device):
        trainer.fit(module, datamodule=datamodule, ckpt_path=ckpt_path)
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


def load_head(path: str | Path) -> FSDModule:
    """A head checkpoint loaded with ``weights_only=True`` (a checkpoint file cannot run code)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"head checkpoint not found: {path}")
    try:
        module = FSDModule.load_from_checkpoint(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises UnpicklingError / RuntimeError / KeyError for foreign files
        raise ValueError(f"{path}: not a loadable FSDModule checkpoint ({type(e).__name__}: {e})") from None
    return module.eval()
