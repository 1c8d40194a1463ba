"""Frames from a data config: a real dataset (``reader`` + ``frames``), a sequence folder (``path``),
with ring indices estimated where the recording has none."""

from __future__ import annotations

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from fusionnet.data.frame import Frame
from fusionnet.data.holdout import HOLDOUTS, elevation_bands
from fusionnet.data.sequence import Sequence
from fusionnet.geometry.lidar import estimate_rings


def load_frames(d: DictConfig) -> list[Frame]:
    """The frames of a real dataset config (``reader`` + ``frames``) or of a sequence folder (``path``)."""
    if d.get("path") is not None:
        return Sequence(d.path).frames()
    return [instantiate(OmegaConf.merge(d.reader, {} if fr is None else {"frame": fr})) for fr in d.frames]


def real_frames(d: DictConfig) -> list[Frame]:
    """Frames (with ring indices) of a real dataset config or of a sequence folder."""
    return with_rings(load_frames(d), d)


def with_rings(frames: list[Frame], d: DictConfig) -> list[Frame]:
    """``frames`` with ring indices: stored ones, or estimated per ``d.rings`` (``method``, ``n``)."""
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


def holdout_frames(d: DictConfig) -> tuple[list[Frame], str]:
    """The frames of a hold-out evaluation and the hold-out used (``data.holdout``, see
    :data:`fusionnet.data.holdout.HOLDOUTS`): ``auto`` is ``rings`` where every frame's points form
    rings (a stored ring field, or rings found per ``data.rings``), else ``elevation_bands``."""
    kind = str(d.get("holdout", "auto"))
    if kind not in HOLDOUTS:
        raise ValueError(f"data.holdout must be one of {list(HOLDOUTS)}, got {kind!r}")
    if kind == "rings":
        return real_frames(d), kind
    frames = load_frames(d)
    if kind == "auto":
        try:
            return with_rings(frames, d), "rings"
        except ValueError as e:
            if "rings" not in str(e):
                raise
            kind = "elevation_bands"
    if kind == "elevation_bands":
        for f in frames:
            f.ring = elevation_bands(f.points, int(d.get("bands", 16)))
    return frames, kind
