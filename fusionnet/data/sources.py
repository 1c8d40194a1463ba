"""Frames from a data config: a real dataset (``reader`` + ``frames``), a sequence folder (``path``),
with ring indices estimated where the recording has none."""

from __future__ import annotations

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from fusionnet.data.frame import Frame
from fusionnet.data.sequence import Sequence
from fusionnet.geometry.lidar import estimate_rings


def real_frames(d: DictConfig) -> list[Frame]:
    """Frames (with ring indices) of a real dataset config or of a sequence folder."""
    if d.get("path") is not None:
        frames = Sequence(d.path).frames()
    else:
        frames = [instantiate(OmegaConf.merge(d.reader, {} if fr is None else {"frame": fr})) for fr in d.frames]
    for f in frames:
        if d.rings.method in ("scan", "elevation") or f.ring is None:
            method = d.rings.method if d.rings.method in ("scan", "elevation") else "elevation"
            f.ring = rings_of(f, d.rings.n, method)
    return frames


def rings_of(f: Frame, n: int | str = "auto", method: str = "elevation") -> torch.Tensor:
    """Ring indices of a frame's points estimated from the finite ones (NaN / inf returns, which
    never project, get ring 0); ``n``: the sensor's beams or ``auto``. Errors name the frame."""
    finite = torch.isfinite(f.points).all(1)
    ring = torch.zeros(len(f.points), dtype=torch.long)
    try:
        ring[finite] = estimate_rings(f.points[finite], n, method)
    except ValueError as e:
        raise ValueError(f"{f.name}: {e}") from None
    return ring
