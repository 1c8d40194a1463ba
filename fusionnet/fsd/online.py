"""What a robot knows at a frame from the current and earlier frames only (SPEC §4 items 8-10):
the LiDAR memory, the self-supervised image detector, and the calibrated per-pixel sources the
probabilistic fusion sums.

:class:`OnlineFreeSpace` is stateful per sequence: :meth:`OnlineFreeSpace.step` takes the sweeps
since the previous frame (LiDAR-only history sweeps and the frame's own), updates the memory,
predicts the image detector's ``P(free)`` from what it learnt on earlier frames, then teaches it
the current frame's LiDAR labels. Nothing reads ground truth.

Per pixel the sources are looked up at the cell where the pixel's ray meets the floor:

* ``memory``: the memory's summed occupancy log-odds (the current sweep is its newest member);
* ``image``: the detector's calibrated ``logit P(free)`` (0 before it has learnt anything);
* ``zone``: 0 blind spot (floor nearer than the lowest beam reaches), 1 beams (floor the beams reach,
  up to :data:`BEAMS_FAR`, 10 m; not the evaluation's region ``lidar_band``, which ends at 20 m),
  2 farther; -1 where the ray never meets the floor inside the grid.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

import torch

from fusionnet.checks import check_number, settings_of, updated
from fusionnet.fsd.conv_detector import ConvDetector, ConvSettings
from fusionnet.fsd.selfsup import KnnSettings, SelfSupervisedDetector
from fusionnet.fsd.stream import FrameStatus, StreamSettings
from fusionnet.geometry.camera import CameraModel
from fusionnet.geometry.extrinsics import Extrinsics
from fusionnet.ogm.grid import GridSpec, floor_points
from fusionnet.ogm.memory import EvidenceMemory, LidarMemory, MemoryGrid, MemorySettings

IMAGE_MODELS = ("knn", "conv")
"""The online image detectors: ``knn`` (:class:`~fusionnet.fsd.selfsup.SelfSupervisedDetector`, a
k-NN vote over floor-distance-aware window features; the default) and ``conv``
(:class:`~fusionnet.fsd.conv_detector.ConvDetector`, a small FCN trained online)."""


class ImageDetector(Protocol):
    """What the online state asks of an image detector (:data:`IMAGE_MODELS`): a frame's
    ``features`` (any object), then ``predict`` (from what was learnt before), then ``learn``."""

    @property
    def trained(self) -> bool: ...

    def features(self, rgb: torch.Tensor, floor_xy: torch.Tensor, floor: torch.Tensor) -> Any: ...

    def predict(self, feats: Any, floor: torch.Tensor) -> torch.Tensor: ...

    def learn(self, feats: Any, labels: torch.Tensor) -> None: ...


NESTED: dict[str, Any] = {"memory": MemorySettings, "selfsup": KnnSettings, "conv": ConvSettings,
                          "stream": StreamSettings}  # fmt: skip
"""The nested settings objects of :class:`OnlineSettings` by key."""


@dataclass(frozen=True)
class OnlineSettings:
    """Everything the online state depends on (``ogm.online``; the same defaults), one frozen,
    hashable object checked when built (:meth:`of` builds it from the YAML's mapping).

    Attributes:
        resolution, size: the memory grid (:class:`~fusionnet.ogm.grid.GridSpec`).
        memory: the LiDAR memory (:class:`~fusionnet.ogm.memory.MemorySettings`).
        image_model: the image detector (:data:`IMAGE_MODELS`); ``selfsup`` the k-NN vote's settings
            (:class:`~fusionnet.fsd.selfsup.KnnSettings`), ``conv`` the FCN's
            (:class:`~fusionnet.fsd.conv_detector.ConvSettings`); both are checked whichever is used.
        label_free, label_occupied: memory log-odds below / above which a pixel is a free / occupied
            training label. label_confirm: in the blind spot a remembered obstacle is an occupied
            label only where the detector's ``P(free)`` is below this (:func:`training_labels`).
        stream: what a faulty stream withholds (:class:`~fusionnet.fsd.stream.StreamSettings`).
    """

    resolution: float = 0.1
    size: float = 20.0
    memory: MemorySettings = field(default_factory=MemorySettings)
    image_model: str = "knn"
    selfsup: KnnSettings = field(default_factory=KnnSettings)
    conv: ConvSettings = field(default_factory=ConvSettings)
    label_free: float = -0.5
    label_occupied: float = 1.0
    label_confirm: float = 0.9
    stream: StreamSettings = field(default_factory=StreamSettings)

    def __post_init__(self):
        for key, cls in NESTED.items():
            if not isinstance(getattr(self, key), cls):
                raise ValueError(f"online.{key} must be {cls.__name__}, got {type(getattr(self, key)).__name__}")
        if self.image_model not in IMAGE_MODELS:
            raise ValueError(f"image_model must be one of {list(IMAGE_MODELS)}, got {self.image_model!r}")
        GridSpec(self.resolution, self.size)
        object.__setattr__(self, "label_free", float(check_number("label_free", self.label_free, high=0)))
        object.__setattr__(self, "label_occupied", float(check_number("label_occupied", self.label_occupied, low=0)))
        c = float(check_number("label_confirm", self.label_confirm, 0, 1, above=True))
        object.__setattr__(self, "label_confirm", c)
        if not (self.label_free < 0 < self.label_occupied):
            raise ValueError(f"need label_free < 0 < label_occupied, got {self.label_free}, {self.label_occupied}")

    @classmethod
    def of(cls, settings: OnlineSettings | Mapping | None) -> OnlineSettings:
        """From a mapping of some keys of ``ogm.online`` (nested ``memory`` / ``selfsup`` / ``conv`` /
        ``stream`` mappings of some of their fields; the others take their defaults), an instance
        or None; an unknown key is one ValueError naming it and the known ones."""
        if isinstance(settings, OnlineSettings):
            return settings
        d = dict(settings or {})
        for key, sub in NESTED.items():
            if key in d and not isinstance(d[key], sub):
                d[key] = sub.of(d[key])
        return settings_of(cls, d, "online")

    def merged(self, overrides: Mapping | None) -> OnlineSettings:
        """These settings with ``overrides`` (keys of ``ogm.online``; a nested mapping updates only
        the fields it names, e.g. ``{"selfsup": {"refine": True}}``)."""
        o = dict(overrides or {})
        for key in NESTED:
            if isinstance(o.get(key), Mapping):
                o[key] = updated(getattr(self, key), o[key])
        return updated(self, o)

    @property
    def spec(self) -> GridSpec:
        return GridSpec(self.resolution, self.size)

    @property
    def labels(self) -> tuple[float, float, float]:
        """``(label_free, label_occupied, label_confirm)``."""
        return self.label_free, self.label_occupied, self.label_confirm

    def detector(self) -> ImageDetector:
        """A new image detector of these settings."""
        return ConvDetector(self.conv) if self.image_model == "conv" else SelfSupervisedDetector(self.selfsup)

    def key(self) -> dict:
        """What the online state's results depend on, as plain data (the evaluation's state key and
        the fusion fit's): the detector's settings only (the k-NN vote's key has no ``conv``), the
        stream's only where they are not the defaults."""
        detector = {"selfsup": asdict(self.selfsup)} if self.image_model == "knn" else {
            "image_model": self.image_model, "conv": asdict(self.conv)}  # fmt: skip
        return {
            "grid": [self.resolution, self.size],
            "memory": asdict(self.memory),
            **detector,
            "labels": list(self.labels),
            **({"stream": asdict(self.stream)} if self.stream != StreamSettings() else {}),
        }


BEAMS_FAR = 10.0
"""Floor distance (m) where the zone ``beams`` ends (the grid's half size at the defaults)."""


@dataclass
class OnlineSources:
    """One frame's per-pixel sources (all (H, W)); see the module doc."""

    memory: torch.Tensor
    image: torch.Tensor
    p_image: torch.Tensor
    zone: torch.Tensor
    labels: torch.Tensor
    grid: MemoryGrid
    ms_memory: float
    ms_image: float
    image_memory: torch.Tensor | None = None
    status: FrameStatus = field(default_factory=FrameStatus)

    def fusion_sources(self, depth: torch.Tensor) -> dict[str, torch.Tensor]:
        """The per-pixel sources the probabilistic fusion sums
        (:data:`fusionnet.fsd.fusion_model.SOURCES`), ``depth`` the depth rule's logit."""
        assert self.image_memory is not None
        return {"memory": self.memory, "image": self.image, "depth": depth, "image_memory": self.image_memory}


class PixelCells:
    """The floor cell of every pixel of a camera (computed once): flat cell index (H, W) long,
    ``floor`` (the ray meets the floor inside the grid), floor points (H, W, 2) and distances."""

    def __init__(self, camera: CameraModel, extrinsics: Extrinsics, h_l: float, spec: GridSpec, device=None):
        xy, down = floor_points(camera, extrinsics, h_l, device=device)
        i, j, inside = spec.cell_of(xy)
        self.xy, self.down = xy, down
        self.floor = down & inside
        self.flat = i * spec.cells + j
        self.distance = torch.where(down, torch.linalg.vector_norm(xy, dim=-1), torch.full_like(xy[..., 0], math.inf))

    def lookup(self, grid: torch.Tensor) -> torch.Tensor:
        """A grid's value at each pixel's floor cell (H, W), 0 off the floor."""
        v = grid.reshape(-1)[self.flat]
        return torch.where(self.floor, v, torch.zeros_like(v))

    def zones(self, blind_range: float, far: float = BEAMS_FAR) -> torch.Tensor:
        z = torch.full(self.floor.shape, -1, dtype=torch.int8, device=self.floor.device)
        z[self.floor & (self.distance >= far)] = 2
        z[self.floor & (self.distance < far)] = 1
        z[self.floor & (self.distance < blind_range)] = 0
        return z


def training_labels(
    memory: torch.Tensor,
    floor: torch.Tensor,
    blind: torch.Tensor,
    p_free: torch.Tensor,
    label_free: float,
    label_occupied: float,
    confirm: float,
) -> torch.Tensor:
    """The detector's training labels (H, W) int8 (1 free, 0 occupied, -1 none) from the memory's
    log-odds at each pixel's floor cell: free below ``label_free``, occupied above ``label_occupied``
    on the floor. In the blind spot no beam sees the cell now: a remembered obstacle that has moved
    (a hand, a ball) leaves occupied cells over floor the camera shows empty, so there an occupied
    label needs the detector's own ``p_free`` below ``confirm`` (a trail it is sure is floor is no
    label; an obstacle it is unsure of still teaches it).

    Example:
        >>> m = torch.tensor([[2.0, 2.0, -1.0]]); on = torch.ones(1, 3, dtype=torch.bool)
        >>> training_labels(m, on, torch.tensor([[True, False, True]]), torch.tensor([[0.95, 0.95, 0.1]]),
        ...                 -0.5, 1.0, 0.9).tolist()
        [[-1, 0, 1]]
    """
    labels = torch.full(memory.shape, -1, dtype=torch.int8, device=memory.device)
    labels[floor & (memory < label_free)] = 1
    labels[floor & (memory > label_occupied) & (~blind | (p_free < confirm))] = 0
    return labels


class OnlineFreeSpace:
    """The per-sequence state (module doc).

    Args:
        h_l: LiDAR height. blind_range: the blind-spot radius (m).
        settings: the :class:`OnlineSettings` (or a mapping of ``ogm.online`` keys; None: the defaults).
    """

    def __init__(self, h_l: float, blind_range: float, settings: OnlineSettings | Mapping | None = None):
        s = self.settings = OnlineSettings.of(settings)
        self.spec, self.h_l, self.blind_range = s.spec, float(h_l), float(blind_range)
        self.memory = LidarMemory(self.spec, h_l, s.memory)
        self.image_memory = EvidenceMemory(self.spec, h_l, self.memory.window, self.memory.decay)
        self._counts: tuple[PixelCells, torch.Tensor] | None = None
        self.image_model = s.image_model
        self.detector: ImageDetector = s.detector()
        self.label_free, self.label_occupied, self.label_confirm = s.labels
        self._cells: tuple | None = None
        self.last_time = -math.inf

    def cells(self, camera: CameraModel, extrinsics: Extrinsics, device=None) -> PixelCells:
        """The pixel -> floor cell map of a camera, kept while the frames share that camera and
        extrinsics (the objects themselves are held, so the check by identity is sound)."""
        c = self._cells
        if c is None or c[0] is not camera or c[1] is not extrinsics or c[2] != str(device):
            c = self._cells = (
                camera,
                extrinsics,
                str(device),
                PixelCells(camera, extrinsics, self.h_l, self.spec, device),
            )
        return c[3]

    def step(
        self, frame, sweeps, learn: bool = True, image: bool = True, pose: bool = True, remember: bool = True
    ) -> OnlineSources:
        """Advance to ``frame`` (a :class:`fusionnet.data.frame.Frame` with ``pose``, ``lidar_time``)
        given the sweeps (``time``, ``pose``, ``points``) since the previous step, in time order.

        What a faulty stream withholds (:mod:`fusionnet.fsd.stream`): ``learn`` False, the detector
        does not learn from the frame; ``image`` False, the image is not looked at (its sources are
        unknown: ``P(free)`` 0.5, logit 0); ``pose`` False, the frame's pose is unknown, so the
        memories are neither asked nor fed (their sources are 0) and the detector does not learn;
        ``remember`` False (a frame that repeats the previous one), the image memory is not fed."""
        if frame.lidar_time < self.last_time:
            raise ValueError(f"{frame.name}: frames must come in time order ({frame.lidar_time} < {self.last_time})")
        t0 = time.perf_counter()
        for s in sweeps:
            if s.time > frame.lidar_time + 1e-9:
                raise ValueError(f"{frame.name}: a sweep at {s.time} s is after the frame ({frame.lidar_time} s)")
            self.memory.add(s.points.to(frame.points.device), s.pose, s.time)
        cells = self.cells(frame.camera, frame.extrinsics, frame.points.device)
        if pose:
            grid = self.memory.query(frame.pose, frame.lidar_time)
        else:
            grid = self.memory.empty(frame.points.device)
        mem = cells.lookup(grid.log_odds)
        t1 = time.perf_counter()
        if image:
            feats = self.detector.features(torch.from_numpy(frame.rgb).to(frame.points.device), cells.xy, cells.down)
            p = self.detector.predict(feats, cells.down)
        else:
            p = torch.where(cells.down, torch.full(cells.down.shape, 0.5, device=cells.down.device), 0.0)
        blind = cells.distance < self.blind_range
        labels = training_labels(mem, cells.floor, blind, p, self.label_free, self.label_occupied, self.label_confirm)
        if learn and image and pose:
            self.detector.learn(feats, labels)
        logit = torch.where(cells.down, torch.logit(p.clamp(1e-4, 1 - 1e-4)), torch.zeros_like(p))
        if pose:
            image_memory = self.image_evidence(cells, logit, frame.pose, frame.lidar_time, add=image and remember)
        else:
            image_memory = torch.zeros_like(logit)
        t2 = time.perf_counter()
        self.last_time = frame.lidar_time
        zone = cells.zones(self.blind_range)
        return OnlineSources(mem, logit, p, zone, labels, grid, (t1 - t0) * 1e3, (t2 - t1) * 1e3, image_memory)

    def clear_memories(self, relocated: bool = False) -> None:
        """Empty the LiDAR and image memories and forget the time (a clock reset or a
        relocalisation). After a relocalisation (``relocated``) the image detector starts over too,
        exactly as a new one (the robot may be on another floor: what it learnt is no evidence
        there); after a clock reset (the same place, a broken time line) it keeps what it learnt.

        Starting over was measured against keeping a bank that passed a check on the first new
        frame's labels (development renderings 5 and 3, the six scenes as one stream, each scene's
        start a relocalisation): calibrated accuracy 0.9827 / 0.9809 against 0.9695 / 0.9737, the
        safe point's false free 0.017 / 0.020 against 0.017 / 0.058."""
        if relocated:
            self.detector = self.settings.detector()
        self.memory.clear()
        self.image_memory.clear()
        self.last_time = -math.inf

    def image_evidence(
        self, cells: PixelCells, logit: torch.Tensor, pose, time: float, add: bool = True
    ) -> torch.Tensor:
        """The image logit averaged per floor cell, added to the image memory (unless not ``add``);
        the memory's decayed mean at each pixel's cell (H, W)."""
        if not add:
            return cells.lookup(self.image_memory.query(pose, time)[0])
        n = self.spec.cells
        idx = cells.flat[cells.floor]
        total = torch.zeros(n * n, dtype=torch.float32, device=logit.device).index_add_(
            0, idx, logit[cells.floor].float()
        )
        if self._counts is None or self._counts[0] is not cells:  # pixels per cell: fixed for a camera
            self._counts = (cells, torch.bincount(idx, minlength=n * n).float())
        self.image_memory.add(total, self._counts[1], pose, time)
        return cells.lookup(self.image_memory.query(pose, time)[0])
