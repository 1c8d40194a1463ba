"""Beam hold-out protocol for scoring densification on real LiDAR without dense ground truth.

Feed a subset of rings to the densifier and score its prediction at the pixels hit by the
held-out rings (and not by the kept ones). The held-out returns are never part of the input.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import torch

from fusionnet.data.frame import Frame
from fusionnet.geometry.projection import project_to_depth_map


@dataclass
class HoldoutSplit:
    """Input and target depth maps (H, W) of one frame (0 = none)."""

    sparse: torch.Tensor
    target: torch.Tensor
    kept_rings: list[int]

    @property
    def target_mask(self) -> torch.Tensor:
        return self.target > 0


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
