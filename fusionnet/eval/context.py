"""Per-frame state shared by the free-space methods: the frame, the densifiers' outputs (computed
once and timed), the trained detectors, and a memo for shared intermediate results (grids, the
image detector's probability map)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from fusionnet.data.frame import Frame
from fusionnet.densify.cache import DensifiedCache, run_densifier
from fusionnet.densify.contract import Densified
from fusionnet.train.detectors import Detectors


def densify(module, frame: Frame, cache: DensifiedCache | None = None, name: str = "") -> Densified:
    """Run a densifier ``forward(grey (B,1,H,W), sparse (B,1,H,W)) -> (depth, variance | None)`` on a
    frame, or load its output from ``cache`` when the densifier is one ``cache`` keeps."""
    return run_densifier(module, frame.grey, frame.sparse, cache, name)


@dataclass
class SequenceState:
    """What persists from frame to frame of one sequence: its sweeps (time order; the frames' own
    and any LiDAR-only ones, :func:`fusionnet.data.sweeps.sequence_sweeps`) and the methods'
    per-sequence objects (the LiDAR memory, the online detector), made on first use by key."""

    sweeps: list = field(default_factory=list)
    store: dict = field(default_factory=dict)

    def get(self, key, factory: Callable):
        if key not in self.store:
            self.store[key] = factory()
        return self.store[key]


@dataclass
class FrameContext:
    """What the methods see for one frame.

    Attributes:
        frame: a frame with ``h_l`` / ``h_c`` set.
        densifiers: name -> densifier module (the evaluated ones).
        detectors: the trained detectors.
        extra_densifiers: densifiers needed as input (e.g. the heads') but not scored.
        cache: outputs of slow densifiers kept across runs (``eval.cache_densified``).
        grids: occupancy grids the grid methods built (for the figures), with their ``grid_spec``.
        sequence: the sequence's state (methods that learn along it need it; frames in order).
        timings: ms of the frame's shared stages (``lidar_memory``, ``image_selfsup[<model>]``), for the tables.
        probabilities: ``P(free)`` (H, W) of the rows that have one (PR curves, figures).
    """

    frame: Frame
    densifiers: dict
    detectors: Detectors
    extra_densifiers: dict = field(default_factory=dict)
    grids: dict = field(default_factory=dict)
    grid_spec: Any = None
    cache: DensifiedCache | None = None
    sequence: SequenceState | None = None
    timings: dict = field(default_factory=dict)
    probabilities: dict = field(default_factory=dict)
    _memo: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.frame.h_l is None or self.frame.h_c is None:
            raise ValueError(f"{self.frame.name}: the rig heights h_l / h_c are unknown (no 'rig' in the manifest)")

    def densified(self, name: str) -> Densified:
        """The named densifier's output on this frame (computed once)."""
        key = ("densified", name)
        if key not in self._memo:
            mod = self.densifiers.get(name, self.extra_densifiers.get(name))
            if mod is None:
                raise KeyError(f"densifier {name!r} is not configured (have {sorted(self.densifiers)})")
            self._memo[key] = densify(mod, self.frame, self.cache, name)
        return self._memo[key]

    def memo(self, key, fn: Callable):
        """``fn()`` computed once per frame under ``key``."""
        if key not in self._memo:
            self._memo[key] = fn()
        return self._memo[key]
