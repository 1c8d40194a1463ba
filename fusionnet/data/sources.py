"""Where frames come from, as objects built from a data config's ``source`` node: a recording read
by a reader function (:class:`RecordingSource`), a sequence folder (:class:`SequenceSource`) or the
built-in scenarios' test rendering (:class:`ScenarioSource`). Each lists its frames without loading
them (:meth:`items`) and loads them with ring indices (:meth:`frames`); ring indices are estimated
where the recording has none."""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from typing import Any

import torch
from hydra.utils import get_method

from fusionnet.data.frame import Frame
from fusionnet.data.holdout import HOLDOUTS, elevation_bands
from fusionnet.data.sequence import Sequence
from fusionnet.geometry.lidar import NotRings, estimate_rings

RING_METHODS = ("field", "scan", "elevation")
Item = tuple[str | None, Callable[[], Frame]]


class Rings:
    """How ring indices are found: ``field`` (the stored ring, else estimated from elevations),
    ``scan`` (from the firing order) or ``elevation``; ``n`` beams or ``auto``."""

    def __init__(self, method: str = "field", n: int | str = "auto"):
        if method not in RING_METHODS:
            raise ValueError(f"data.rings.method must be one of {list(RING_METHODS)}, got {method!r}")
        if n != "auto" and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
            raise ValueError(f"data.rings.n must be a positive integer or auto, got {n!r}")
        self.method, self.n = method, n

    @classmethod
    def of(cls, rings: Rings | Mapping | None) -> Rings:
        if isinstance(rings, Rings):
            return rings
        r = dict(rings or {})
        unknown = set(r) - {"method", "n"}
        if unknown:
            raise ValueError(f"data.rings: unknown keys {sorted(unknown)} (method, n)")
        return cls(**r)

    def apply(self, frames: list[Frame]) -> list[Frame]:
        """``frames`` with ring indices (stored ones kept with ``field``)."""
        for f in frames:
            if self.method != "field" or f.ring is None:
                f.ring = rings_of(f, self.n, "elevation" if self.method == "field" else self.method)
        return frames


class FrameSource:
    """Frames of a data set: :meth:`items` names and loaders (nothing loaded), :meth:`load` the
    frames as stored, :meth:`frames` with ring indices (:class:`Rings`)."""

    rings: Rings

    def items(self) -> list[Item]:
        raise NotImplementedError

    def load(self) -> list[Frame]:
        """The frames as stored (no ring estimation)."""
        return [load() for _, load in self.items()]

    def frames(self) -> list[Frame]:
        """The frames with ring indices (:class:`Rings`)."""
        return self.rings.apply(self.load())


class RecordingSource(FrameSource):
    """Frames read by ``reader`` (a config node ``{_target_: <function>, ...}`` or a callable),
    called once per entry of ``frames`` as ``reader(frame=<entry>)`` (``None``: the reader's default).

    Example:
        >>> reader = {"_target_": "fusionnet.data.readers.kitti.read_kitti_object_frame", "root": "x"}
        >>> src = RecordingSource(reader=reader, frames=["000000"])
        >>> [name for name, _ in src.items()]
        [None]
    """

    def __init__(self, *, reader: Any, frames: list, rings: Mapping | Rings | None = None):
        if callable(reader):
            self.reader = reader
        else:
            node = dict(reader or {})
            target = node.pop("_target_", None)
            if not target:
                raise ValueError("data.reader needs a _target_ (the reader function)")
            try:
                fn = get_method(str(target))
            except Exception as e:
                raise ValueError(f"data.reader._target_ {target!r} is not a function: {e}") from None
            self.reader = functools.partial(fn, **node)
        self.entries = list(frames or [])
        if not self.entries:
            raise ValueError("data.frames is empty: name the frames to read ([null] for the reader's default)")
        self.rings = Rings.of(rings)

    def items(self) -> list[Item]:
        return [(None, functools.partial(self.reader, **({} if fr is None else {"frame": fr}))) for fr in self.entries]


class SequenceSource(FrameSource):
    """The frames of a sequence folder (``fusionnet-import`` / ``fusionnet-simulate``)."""

    def __init__(self, *, path: str, rings: Mapping | Rings | None = None):
        if path is None or str(path) in ("", "???"):
            raise ValueError("data.path is not set: the sequence folder to read")
        self.path, self.rings = str(path), Rings.of(rings)

    def items(self) -> list[Item]:
        return sequence_items(Sequence(self.path))


class ScenarioSource(FrameSource):
    """Every frame of the built-in scenarios' rendering ``seed`` (rendered on first use)."""

    def __init__(self, *, scenes: Any, scenarios: list[int], seed: int):
        self.scenes, self.scenarios, self.seed = scenes, [int(s) for s in scenarios], int(seed)
        self.rings = Rings("field")

    def items(self) -> list[Item]:
        self.scenes.prepare_data((self.seed,))
        return [it for s in self.scenarios for it in sequence_items(Sequence(self.scenes.sequence_dir(s, self.seed)))]


def sequence_items(seq: Sequence) -> list[Item]:
    return [(seq.frame_name(i), functools.partial(seq.load, i)) for i in range(len(seq))]


def rings_of(f: Frame, n: int | str = "auto", method: str = "elevation") -> torch.Tensor:
    """Ring indices of a frame's points estimated from the finite ones (NaN / inf returns, which
    never project, get ring 0); ``n``: the sensor's beams or ``auto``. Errors name the frame."""
    finite = torch.isfinite(f.points).all(1)
    ring = torch.zeros(len(f.points), dtype=torch.long)
    try:
        ring[finite] = estimate_rings(f.points[finite], n, method)
    except ValueError as e:  # NotRings stays NotRings
        raise type(e)(f"{f.name}: {e}") from None
    return ring


def holdout_frames(source: FrameSource, kind: str = "auto", bands: int = 16) -> tuple[list[Frame], str]:
    """The frames of a hold-out evaluation and the hold-out used (:data:`fusionnet.data.holdout.HOLDOUTS`):
    ``auto`` is ``rings`` where every frame's points form rings (a stored ring field, or rings found
    per the source's :class:`Rings`), else ``elevation_bands`` (``bands`` equal-count bands)."""
    if kind not in HOLDOUTS:
        raise ValueError(f"data.holdout must be one of {list(HOLDOUTS)}, got {kind!r}")
    if kind == "rings":
        return source.frames(), kind
    frames = source.load()
    if kind == "auto":
        try:
            return source.rings.apply(frames), "rings"
        except NotRings:
            kind = "elevation_bands"
    if kind == "elevation_bands":
        for f in frames:
            f.ring = elevation_bands(f.points, int(bands))
    return frames, kind
