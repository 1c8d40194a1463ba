"""Beam hold-out protocol for scoring densification on real LiDAR without dense ground truth.

Feed a subset of rings to the densifier and score its prediction at the pixels hit by the
held-out rings (and not by the kept ones). The held-out returns are never part of the input.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import ClassVar, Protocol

import torch

from fusionnet.checks import check_number
from fusionnet.data.frame import Frame
from fusionnet.geometry.projection import project_to_depth_map


@dataclass
class HoldoutSplit:
    """Input and target depth maps (H, W) of one frame (0 = none)."""

    sparse: torch.Tensor
    target: torch.Tensor
    kept_rings: list[int]


def ring_holdout(frame: Frame, keep_every: int = 4, offset: int = 0) -> HoldoutSplit:
    """Keep rings ``offset, offset + keep_every, ...``; target = the other rings' returns.

    Target pixels that also hold an input return are removed from the target, so the score
    is on pixels the densifier had to fill.

    Raises:
        ValueError: when the frame has no ring index.
    """
    if frame.ring is None:
        raise ValueError(f"{frame.name}: no ring index (use fusionnet.geometry.estimate_rings first)")
    if keep_every < 2 or not 0 <= offset < keep_every:
        raise ValueError(f"need keep_every >= 2 and 0 <= offset < keep_every, got {keep_every}, {offset}")
    keep = (frame.ring % keep_every) == offset
    sparse = project_to_depth_map(frame.points[keep], frame.camera, frame.extrinsics)
    target = project_to_depth_map(frame.points[~keep], frame.camera, frame.extrinsics)
    target = torch.where(sparse > 0, torch.zeros_like(target), target)
    rings = sorted(int(r) for r in torch.unique(frame.ring[keep]))
    return HoldoutSplit(sparse, target, rings)


def ring_leave_one_out(frame: Frame, rings: Iterable[int] | None = None):
    """Yield one split per ring: every other ring is the input, that ring is the target (the VLP-16
    protocol: with 16 beams, dropping 3 of 4 would leave too little). ``rings``: hold out only these
    (e.g. the rings a fitted config never read), in the order given.

    Raises:
        ValueError: when the frame has no ring index, or ``rings`` is empty, repeats a ring or
            names a ring the frame does not have.
    """
    if frame.ring is None:
        raise ValueError(f"{frame.name}: no ring index (use fusionnet.geometry.estimate_rings first)")
    have = sorted(int(x) for x in torch.unique(frame.ring))
    order = have if rings is None else [int(r) for r in rings]
    if not order:
        raise ValueError(f"{frame.name}: no ring to hold out")
    if len(set(order)) != len(order):
        raise ValueError(f"{frame.name}: rings to hold out {order} repeat a ring (it would be scored twice)")
    missing = sorted(set(order) - set(have))
    if missing:
        raise ValueError(f"{frame.name}: rings {missing} to hold out are not in the frame (it has {have})")
    for r in order:
        held = frame.ring == r
        sparse = project_to_depth_map(frame.points[~held], frame.camera, frame.extrinsics)
        target = project_to_depth_map(frame.points[held], frame.camera, frame.extrinsics)
        target = torch.where(sparse > 0, torch.zeros_like(target), target)
        yield HoldoutSplit(sparse, target, [x for x in have if x != r])


HOLDOUTS = ("auto", "rings", "elevation_bands", "blocks")
"""``data.holdout``: by the sensor's rings, by elevation bands of equal counts (LiDARs whose points
form no rings: solid-state, merged), by blocks of the image, or ``auto`` (rings where the points form
rings, else elevation bands)."""


def elevation_bands(points: torch.Tensor, n_bands: int = 16) -> torch.Tensor:
    """A band index per point (N,) long in ``[0, n_bands)``: the elevation angle's equal-count bands
    (quantiles over the finite points; 0 = lowest), the stand-in for rings of a LiDAR without them.
    Non-finite points get band 0 (they never project).

    Example:
        >>> pts = torch.tensor([[1.0, 0, z] for z in (-0.3, -0.1, 0.1, 0.3)])
        >>> elevation_bands(pts, 2).tolist()
        [0, 0, 1, 1]
    """
    if isinstance(n_bands, bool) or not isinstance(n_bands, int) or n_bands < 2:
        raise ValueError(f"data.bands must be an integer >= 2, got {n_bands!r}")
    finite = torch.isfinite(points).all(1)
    elev = torch.atan2(points[:, 2], torch.hypot(points[:, 0], points[:, 1]))
    band = torch.zeros(len(points), dtype=torch.long, device=points.device)
    if int(finite.sum()) < n_bands:
        raise ValueError(f"{int(finite.sum())} finite points cannot make {n_bands} elevation bands")
    e = elev[finite].double()
    edges = torch.quantile(e, torch.linspace(0, 1, n_bands + 1, dtype=torch.float64, device=e.device)[1:-1])
    band[finite] = torch.bucketize(e, edges, right=True).clamp_(0, n_bands - 1)
    return band


def block_holdout(frame: Frame, block: int = 32, keep_every: int = 4, offset: int = 0) -> HoldoutSplit:
    """Hold out by image blocks: the returns landing in the ``block`` x ``block`` pixel tiles with
    ``(tile row + tile column) % keep_every == offset`` are the input, the others the target (diagonal
    stripes: every row and column of tiles keeps some input). Needs no ring structure at all; the
    gaps to fill are wider than a ring's, so its errors are not comparable with the ring protocol's.
    """
    if isinstance(block, bool) or not isinstance(block, int) or block < 2:
        raise ValueError(f"data.block must be an integer >= 2 pixels, got {block!r}")
    if keep_every < 2 or not 0 <= offset < keep_every:
        raise ValueError(f"need keep_every >= 2 and 0 <= offset < keep_every, got {keep_every}, {offset}")
    depth, index = project_to_depth_map(frame.points, frame.camera, frame.extrinsics, return_index=True)
    H, W = depth.shape
    rows = torch.arange(H, device=depth.device)[:, None] // block
    cols = torch.arange(W, device=depth.device)[None, :] // block
    keep = ((rows + cols) % keep_every) == offset
    sparse = torch.where(keep, depth, torch.zeros_like(depth))
    target = torch.where(keep, torch.zeros_like(depth), depth)
    return HoldoutSplit(sparse, target, [])


class HoldoutProtocol(Protocol):
    """How a frame's returns are split into the densifier's input and the scored targets: ``splits``
    gives one or more :class:`HoldoutSplit` per frame (their errors are pooled); ``kind`` is the
    rows' ``protocol`` field; ``input_rings`` is ``(keep_every, offset)`` where the input is the rings
    ``ring % keep_every == offset`` (the frame's input-only interval reference reads them), else None."""

    kind: ClassVar[str]

    def splits(self, frame: Frame) -> list[HoldoutSplit]: ...

    @property
    def input_rings(self) -> tuple[int, int] | None: ...

    def describe(self, unit: str) -> str: ...


def _keep_every(keep_every, offset) -> tuple[int, int]:
    k = check_number("data.keep_every", keep_every, 2, integer=True)
    if isinstance(offset, bool) or not isinstance(offset, int):
        raise ValueError(f"data.ring_offset must be an integer, got {offset!r}")
    if not 0 <= offset < k:
        raise ValueError(f"data.ring_offset must lie in [0, keep_every = {k}), got {offset}")
    return k, offset


@dataclass(frozen=True)
class KeepEvery:
    """The rings ``ring % keep_every == offset`` are the input, every other ring is scored
    (:func:`ring_holdout`; ``data.protocol=every``).

    Example:
        >>> KeepEvery(4, 1).describe("ring")
        '1 ring in 4 as input, rings 1 mod 4'
    """

    keep_every: int = 4
    offset: int = 0
    kind: ClassVar[str] = "every"

    def __post_init__(self):
        _keep_every(self.keep_every, self.offset)

    def splits(self, frame: Frame) -> list[HoldoutSplit]:
        return [ring_holdout(frame, self.keep_every, self.offset)]

    @property
    def input_rings(self) -> tuple[int, int] | None:
        return self.keep_every, self.offset

    def describe(self, unit: str) -> str:
        what = f"1 {unit} in {self.keep_every} as input"
        return what + (f", rings {self.offset} mod {self.keep_every}" if self.offset else "")


def _ring_list(rings) -> tuple[int, ...]:
    if (
        isinstance(rings, str)
        or not isinstance(rings, Sequence)
        or not all(isinstance(x, int) and not isinstance(x, bool) for x in rings)
    ):
        raise ValueError(f"data.loo_rings must be a list of ring indices, e.g. [1,3,5], got {rings!r}")
    return tuple(rings)


@dataclass(frozen=True)
class LeaveOneOut:
    """Each ring in turn is scored with every other ring as the input; ``rings``: only these are
    held out (None: all; :func:`ring_leave_one_out`; ``data.protocol=leave_one_out``)."""

    rings: tuple[int, ...] | None = None
    kind: ClassVar[str] = "leave_one_out"

    def __post_init__(self):
        if self.rings is not None:
            object.__setattr__(self, "rings", _ring_list(self.rings))

    def splits(self, frame: Frame) -> list[HoldoutSplit]:
        return list(ring_leave_one_out(frame, self.rings))

    @property
    def input_rings(self) -> tuple[int, int] | None:
        return None

    def describe(self, unit: str) -> str:
        return f"each {unit} held out in turn" if self.rings is None else f"rings {list(self.rings)} held out in turn"


@dataclass(frozen=True)
class Blocks:
    """The returns in the image tiles ``(tile row + tile column) % keep_every == offset`` are the
    input, the others scored (:func:`block_holdout`; ``data.holdout=blocks``): no ring is read, so
    there is no input-ring reference."""

    block: int = 32
    keep_every: int = 4
    offset: int = 0
    kind: ClassVar[str] = "every"

    def __post_init__(self):
        check_number("data.block", self.block, 2, integer=True)
        _keep_every(self.keep_every, self.offset)

    def splits(self, frame: Frame) -> list[HoldoutSplit]:
        return [block_holdout(frame, self.block, self.keep_every, self.offset)]

    @property
    def input_rings(self) -> tuple[int, int] | None:
        return None

    def describe(self, unit: str) -> str:
        return f"1 {self.block}-pixel block in {self.keep_every} as input"


PROTOCOLS = {"every": KeepEvery, "leave_one_out": LeaveOneOut}
"""``data.protocol``: the ring protocols by name (``data.holdout=blocks`` is :class:`Blocks`)."""


def holdout_protocol(
    protocol: str = "every",
    holdout: str = "auto",
    keep_every: int = 4,
    ring_offset: int = 0,
    loo_rings: Sequence[int] | None = None,
    block: int = 32,
) -> HoldoutProtocol:
    """The protocol the data settings name (``data.protocol``, ``data.holdout``, ``data.keep_every``,
    ``data.ring_offset``, ``data.loo_rings``, ``data.block``; built by ``configs/task/holdout.yaml``
    and ``fusionnet-fit``); a setting that does not apply to it is refused in one line.

    Example:
        >>> holdout_protocol("leave_one_out", loo_rings=[1, 3])
        LeaveOneOut(rings=(1, 3))
    """
    if protocol not in PROTOCOLS:
        raise ValueError(f"unknown hold-out protocol {protocol!r}; use one of {list(PROTOCOLS)}")
    if holdout not in HOLDOUTS:
        raise ValueError(f"data.holdout must be one of {list(HOLDOUTS)}, got {holdout!r}")
    if protocol != "leave_one_out" and loo_rings is not None:
        raise ValueError(f"data.loo_rings applies to the leave_one_out protocol, not {protocol!r}")
    if protocol == "leave_one_out":
        if holdout == "blocks":
            raise ValueError(f"data.holdout=blocks takes the keep-every protocol, not data.protocol={protocol!r}")
        if isinstance(ring_offset, bool) or not isinstance(ring_offset, int):
            raise ValueError(f"data.ring_offset must be an integer, got {ring_offset!r}")
        if ring_offset:
            raise ValueError(
                f"data.ring_offset applies to the keep-every protocol, not {protocol!r} (every ring is held out)"
            )
        return LeaveOneOut(None if loo_rings is None else _ring_list(loo_rings))
    if holdout == "blocks":
        return Blocks(block, keep_every, ring_offset)
    return KeepEvery(keep_every, ring_offset)
