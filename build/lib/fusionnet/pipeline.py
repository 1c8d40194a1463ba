"""Per-frame building blocks shared by ``fusionnet-eval``, ``fusionnet-train`` and the figures.

Data flow: sequence frame -> sparse depth (geometry) -> densified depth + variance (densify) ->
free-space masks from depth / image / grids / learned head (fsd, ogm) -> metrics.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from fusionnet.data.sequence import Sequence
from fusionnet.geometry.camera import CameraModel
from fusionnet.geometry.extrinsics import Extrinsics
from fusionnet.geometry.projection import project_to_depth_map
from fusionnet.paths import CONFIG_DIR


@dataclass
class Frame:
    """One evaluation frame (arrays (H, W) unless noted)."""

    name: str
    rgb: np.ndarray
    grey: torch.Tensor
    sparse: torch.Tensor
    points: torch.Tensor
    gt_free: torch.Tensor
    gt_range: torch.Tensor
    camera: CameraModel
    extrinsics: Extrinsics
    h_c: float
    h_l: float
    pose: np.ndarray


def load_frames(seq_dir: str | Path) -> list[Frame]:
    """All frames of a sequence with ground truth."""
    seq = Sequence(seq_dir)
    rig = seq.manifest.get("rig", {})
    h_l = float(rig.get("h_l", 0.61))
    h_c = float(rig.get("h_c", h_l + float(seq.extrinsics.camera_centre[2])))
    out = []
    for i in range(len(seq)):
        f = seq.load(i)
        if f.gt_free is None or f.gt_range is None:
            raise ValueError(f"{seq_dir}: frame {i} has no ground truth (gt/*.npz)")
        sparse = project_to_depth_map(f.points, seq.camera_of(i), seq.extrinsics_of(i))
        out.append(
            Frame(
                f"{seq.name}/{i:03d}",
                f.rgb,
                f.grey,
                sparse,
                f.points,
                f.gt_free,
                f.gt_range,
                seq.camera_of(i),
                seq.extrinsics_of(i),
                h_c,
                h_l,
                f.pose,
            )
        )
    return out


def densifier_config(name: str) -> DictConfig:
    """``configs/densifier/<name>.yaml`` with its defaults list merged (works inside and outside Hydra)."""
    path = CONFIG_DIR / "densifier" / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in (CONFIG_DIR / "densifier").glob("*.yaml"))
        raise ValueError(f"unknown densifier {name!r}; known: {known}")
    cfg = OmegaConf.load(path)
    if "defaults" in cfg:
        bases = [densifier_config(d) for d in cfg.defaults if d != "_self_"]
        cfg = OmegaConf.merge(*bases, {k: v for k, v in cfg.items() if k != "defaults"})
    return cfg


def build_densifier(cfg: DictConfig | dict | str):
    """Instantiate a densifier from a config node (or a config name)."""
    if isinstance(cfg, str):
        cfg = densifier_config(cfg)
    return instantiate(cfg)


def densify(module, frame: Frame) -> tuple[torch.Tensor, torch.Tensor | None]:
    """(H, W) depth and variance (None for methods without one) of a frame."""
    with torch.inference_mode():
        d, v = module(frame.grey[None, None], frame.sparse[None, None])
    return d[0, 0], (None if v is None else v[0, 0])
