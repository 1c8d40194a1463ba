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
* ``zone``: 0 blind spot (floor nearer than the lowest beam reaches), 1 beam band (up to 10 m),
  2 farther; -1 where the ray never meets the floor inside the grid.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import torch

from fusionnet.fsd.conv_detector import ConvDetector
from fusionnet.fsd.selfsup import SelfSupervisedDetector
from fusionnet.fsd.stream import FrameStatus
from fusionnet.geometry.camera import CameraModel
from fusionnet.geometry.extrinsics import Extrinsics
from fusionnet.ogm.grid import GridSpec, floor_points
from fusionnet.ogm.memory import EvidenceMemory, LidarMemory, MemoryGrid, MemorySettings

IMAGE_MODELS = ("knn", "conv")
"""The online image detectors: ``knn`` (:class:`~fusionnet.fsd.selfsup.SelfSupervisedDetector`, a
k-NN vote over floor-distance-aware window features; the default) and ``conv``
(:class:`~fusionnet.fsd.conv_detector.ConvDetector`, a small FCN trained online)."""


def check_detector_settings(selfsup: dict | None, conv: dict | None) -> None:
    """Refuse bad settings of either image detector now (each names its setting), whichever is used."""
    SelfSupervisedDetector(**(selfsup or {}))
    ConvDetector(**(conv or {}))


class ImageDetector(Protocol):
    """What the online state asks of an image detector (:data:`IMAGE_MODELS`): a frame's
    ``features`` (any object), then ``predict`` (from what was learnt before), then ``learn``."""

    @property
    def trained(self) -> bool: ...

    def features(self, rgb: torch.Tensor, floor_xy: torch.Tensor, floor: torch.Tensor) -> Any: ...

    def predict(self, feats: Any, floor: torch.Tensor) -> torch.Tensor: ...

    def learn(self, feats: Any, labels: torch.Tensor) -> None: ...

    def relocated(self) -> None: ...


BAND_FAR = 10.0
"""Floor distance (m) where the zone ``band`` ends (the grid's half size at the defaults)."""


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

    def zones(self, blind_range: float, far: float = BAND_FAR) -> torch.Tensor:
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
        spec: the grid. h_l: LiDAR height. blind_range: the blind-spot radius (m).
        memory: keyword arguments of :class:`fusionnet.ogm.memory.LidarMemory`.
        selfsup: keyword arguments of :class:`fusionnet.fsd.selfsup.SelfSupervisedDetector`.
        label_free, label_occupied: memory log-odds below / above which a pixel is a free /
            occupied training label.
        label_confirm: in the blind spot a remembered obstacle is an occupied label only where the
            detector's ``P(free)`` is below this (:func:`training_labels`; 1 keeps every one).
    """

    def __init__(
        self,
        spec: GridSpec,
        h_l: float,
        blind_range: float,
        memory: dict | None = None,
        selfsup: dict | None = None,
        label_free: float = -0.5,
        label_occupied: float = 1.0,
        label_confirm: float = 0.9,
        image_model: str = "knn",
        conv: dict | None = None,
    ):
        if not (label_free < 0 < label_occupied):
            raise ValueError(f"need label_free < 0 < label_occupied, got {label_free}, {label_occupied}")
        if not (0.0 < float(label_confirm) <= 1.0):
            raise ValueError(f"label_confirm must lie in (0, 1], got {label_confirm}")
        self.spec, self.h_l, self.blind_range = spec, float(h_l), float(blind_range)
        self.memory = LidarMemory(spec, h_l, MemorySettings.of(memory))
        self.image_memory = EvidenceMemory(spec, h_l, self.memory.window, self.memory.tau)
        self._counts: tuple[PixelCells, torch.Tensor] | None = None
        if image_model not in IMAGE_MODELS:
            raise ValueError(f"image_model must be one of {list(IMAGE_MODELS)}, got {image_model!r}")
        self.image_model = image_model
        self.detector: ImageDetector = (
            ConvDetector(**(conv or {})) if image_model == "conv" else SelfSupervisedDetector(**(selfsup or {}))
        )
        self.label_free, self.label_occupied = float(label_free), float(label_occupied)
        self.label_confirm = float(label_confirm)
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

    def clear_memories(self) -> None:
        """Empty the LiDAR and image memories and forget the time (a clock reset or a
        relocalisation); the detector keeps what it learnt, and tests it on the next frame
        (``relocated()``: the k-NN vote drops a bank that votes at chance on a new floor)."""
        self.detector.relocated()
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
