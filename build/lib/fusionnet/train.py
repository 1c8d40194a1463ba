"""``fusionnet-train``: train the learned free-space head on the scenarios (Hydra + Lightning).

Inputs per pixel: grey, GP-fused depth and log-variance (choose with ``model.inputs``). Training
frames come from the training rendering of each scenario, validation from the test rendering.
Checkpoints and CSV logs go to the run directory; ``ckpt_path=<file>`` resumes.
"""

from __future__ import annotations

from pathlib import Path

import hydra
import lightning as L
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from torch.utils.data import DataLoader, Dataset

from fusionnet.paths import CONFIG_DIR, register_resolvers


class FrameTensors(Dataset):
    """Frames as dicts of (1, H, W) tensors: grey, depth, var, gt_free (densified once, kept in memory).

    Args:
        frames: :class:`fusionnet.pipeline.Frame` list.
        densifier: module giving depth and variance.
        crop: if set, each access returns a random ``crop`` x ``crop`` window (training
            augmentation; the head is fully convolutional, so it runs on full frames afterwards).
        seed: crop sampling seed.
    """

    def __init__(self, frames, densifier, crop: int | None = None, seed: int = 0):
        from fusionnet.pipeline import densify

        self.crop = crop
        self.gen = torch.Generator().manual_seed(seed)
        self.items = []
        for f in frames:
            depth, var = densify(densifier, f)
            if var is None:
                var = torch.ones_like(depth)
            self.items.append(
                {
                    "grey": f.grey[None].float(),
                    "depth": depth[None].float().clone(),
                    "var": var[None].float().clone(),
                    "gt_free": f.gt_free[None].float(),
                }
            )

    def __len__(self):
        return len(self.items)

    def __getitem__(self, i):
        it = self.items[i]
        if not self.crop:
            return it
        H, W = it["grey"].shape[-2:]
        c = min(self.crop, H, W)
        r0 = int(torch.randint(0, H - c + 1, (1,), generator=self.gen))
        c0 = int(torch.randint(0, W - c + 1, (1,), generator=self.gen))
        return {k: v[..., r0 : r0 + c, c0 : c0 + c] for k, v in it.items()}


def _densifier(cfg: DictConfig):
    from fusionnet.pipeline import build_densifier, densifier_config

    return build_densifier(cfg.densifier if cfg.get("densifier") is not None else densifier_config("gp"))


def make_trainer(cfg: DictConfig, out_dir: Path, **overrides) -> L.Trainer:
    """A Trainer from ``cfg.trainer`` with the CSV (or configured) logger and a checkpoint callback."""
    logger = instantiate(cfg.logger, save_dir=str(out_dir)) if cfg.get("logger") else False
    ckpt = L.pytorch.callbacks.ModelCheckpoint(
        dirpath=str(out_dir / "checkpoints"), save_last=True, monitor="val/loss", mode="min"
    )
    kw = OmegaConf.to_container(cfg.trainer, resolve=True)
    kw.update(overrides)
    return L.Trainer(logger=logger, callbacks=[ckpt], default_root_dir=str(out_dir), **kw)


def train_heads(cfg: DictConfig, train_frames, test_frames: dict, out_dir: Path) -> dict:
    """Train one head per input set in ``cfg.model.ablation`` (used by ``fusionnet-eval``)."""
    from fusionnet.fsd.head import FSDModule

    dens = _densifier(cfg)
    train_ds = FrameTensors(train_frames, dens, cfg.model.crop, cfg.seed)
    val_ds = FrameTensors([f for fs in test_frames.values() for f in fs][:: max(1, cfg.model.val_stride)], dens)
    heads = {}
    for inputs in cfg.model.ablation:
        L.seed_everything(cfg.seed, workers=True)
        module = FSDModule(tuple(inputs), cfg.model.width, instantiate(cfg.model.optimizer))
        trainer = make_trainer(
            cfg, out_dir / "heads" / "+".join(inputs), enable_progress_bar=False, enable_model_summary=False
        )
        trainer.fit(
            module,
            DataLoader(train_ds, batch_size=cfg.model.batch_size, shuffle=True),
            DataLoader(val_ds, batch_size=cfg.model.batch_size),
        )
        module.eval()
        heads[module.name] = module
    return heads


def train(cfg: DictConfig, out_dir: str | Path | None = None) -> dict:
    """Train one head (``cfg.model.inputs``); returns the best/last checkpoint paths and final metrics."""
    from fusionnet.data.datamodule import ScenarioDataModule
    from fusionnet.fsd.head import FSDModule
    from fusionnet.pipeline import load_frames

    out_dir = Path(out_dir or cfg.paths.output_dir)
    L.seed_everything(cfg.seed, workers=True)
    d = cfg.data
    dm = ScenarioDataModule(d.scenarios, d.cache_dir, d.frames, d.width, d.height, d.train_seed, d.test_seed)
    dm.prepare_data()
    dens = _densifier(cfg)
    train_ds = FrameTensors(
        [f for s in d.scenarios for f in load_frames(dm.sequence_dir(s, d.train_seed))], dens, cfg.model.crop, cfg.seed
    )
    val_ds = FrameTensors([f for s in d.scenarios for f in load_frames(dm.sequence_dir(s, d.test_seed))], dens)
    module = FSDModule(tuple(cfg.model.inputs), cfg.model.width, instantiate(cfg.model.optimizer))
    trainer = make_trainer(cfg, out_dir)
    trainer.fit(
        module,
        DataLoader(train_ds, batch_size=cfg.model.batch_size, shuffle=True),
        DataLoader(val_ds, batch_size=cfg.model.batch_size),
        ckpt_path=cfg.get("ckpt_path"),
    )
    cb = trainer.checkpoint_callback
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items()}
    if trainer.is_global_zero:
        print(f"{module.name}: {metrics}; best checkpoint {cb.best_model_path}; last {cb.last_model_path}")
    return {"best": cb.best_model_path, "last": cb.last_model_path, "metrics": metrics, "out_dir": str(out_dir)}


@hydra.main(version_base="1.3", config_path=str(CONFIG_DIR), config_name="train")
def main(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig

    torch.set_num_threads(cfg.threads)
    train(cfg, HydraConfig.get().runtime.output_dir)


register_resolvers()

if __name__ == "__main__":
    main()
