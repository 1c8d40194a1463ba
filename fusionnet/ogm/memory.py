"""LiDAR memory (SPEC §4 item 8): the evidence of the last ``window`` seconds of sweeps, moved into the
current robot frame by the trajectory's poses, decaying with age.

Each sweep gives per-cell occupancy log-odds (:func:`sweep_log_odds`): ``l_occ`` where a return
stands higher than ``obstacle_height`` above the floor, and free evidence ``l_free`` scaled by the
beam coverage (:func:`fusionnet.ogm.coverage.pass_height`: full where a beam grazed the floor,
nothing where it passed ``free_height`` or more above it). A cell holding returns that stand clearly
above the floor but below ``obstacle_height`` (a cable, a flat toy: :func:`raised_cells`) is a hit
on something, not a floor the beam grazed: it gets ``l_raised`` instead of free evidence.
:class:`LidarMemory` keeps the sweeps' grids with their poses and, asked at a time and pose, warps
each into the current frame (nearest cell, no resampling drift: every sweep is warped from its own
grid) and sums them weighted by ``exp(-age / decay)``. A static box seen by the beams stays known
as the robot drives up to it and it enters the blind spot; a ball that rolled on leaves evidence
that fades within a few ``decay`` times (and is overwritten at once where the beams see the floor it left).
Causal: a query sees only sweeps at or before its time. :class:`EvidenceMemory` keeps a per-cell
value of earlier frames the same way (the image detector's logit) as a decayed mean.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np
import torch

from fusionnet.checks import check_number, settings_of
from fusionnet.ogm.coverage import pass_height
from fusionnet.ogm.grid import GridSpec


def sweep_log_odds(
    points: torch.Tensor,
    h_l: float,
    spec: GridSpec,
    obstacle_height: float = 0.10,
    l_occ: float = 2.0,
    l_free: float = -1.0,
    free_height: float = 0.15,
    l_raised: float = 2.0,
    raised_sigma: float = 3.0,
) -> torch.Tensor:
    """One sweep's occupancy log-odds per cell (X, Y) float32 (positive: occupied).

    Occupied cells (a return higher than ``obstacle_height``) get ``l_occ``; raised cells
    (:func:`raised_cells`) ``l_raised``; the others ``l_free * max(0, 1 - pass_height /
    free_height)``, 0 where no beam passed low enough.
    """
    check_evidence(obstacle_height, l_occ, l_free, free_height)
    n = spec.cells
    pts = points[torch.isfinite(points).all(1)].float()
    high = pts[:, 2] + h_l > obstacle_height
    i, j, inside = spec.cell_of(pts[:, :2])
    occ = torch.zeros(n * n, dtype=torch.bool, device=points.device)
    occ[(i * n + j)[inside & high]] = True
    ph = pass_height(pts, h_l, spec, max_height=free_height)
    free = l_free * (1 - ph / free_height).clamp(0, 1)
    if l_raised > 0:
        raised = raised_cells(pts, h_l, spec, obstacle_height, raised_sigma, cells=(i * n + j, inside)).view(n, n)
        free = torch.where(raised, torch.full_like(free, l_raised), free)
    return torch.where(occ.view(n, n), torch.full_like(free, l_occ), free)


def raised_cells(
    points: torch.Tensor,
    h_l: float,
    spec: GridSpec,
    obstacle_height: float,
    raised_sigma: float,
    min_returns: int = 2,
    max_range: float = 6.0,
    cells: tuple[torch.Tensor, torch.Tensor] | None = None,
) -> torch.Tensor:
    """Cells (X * Y,) bool with at least ``min_returns`` returns higher than ``raised_sigma`` times
    the sweep's floor-height noise above its floor plane, and none above ``obstacle_height``.

    The floor is the sweep's own: a plane ``h = a + b x + c y`` fitted (:func:`floor_plane`) to the
    returns within ``obstacle_height`` of the nominal floor, which takes out the platform's roll and
    pitch at the sweep. The noise is measured on the returns below that plane (only noise puts a
    return there; those above it mix floor and objects): ``sigma = 1.4826 * median(|h|)`` (a
    half-normal's median is 0.674 sigma). Two returns per cell keep a single noisy return from
    raising a floor cell (3 sigma: 0.13 % of floor returns each). No cell is raised when fewer than
    20 returns lie near the floor (no estimate). Only returns within ``max_range`` count: farther
    out the platform's vibration during the sweep bends the floor more than a plane follows (at the
    scenarios' outdoor vibration, 0.8 degrees, the plane's residuals grow from about 0.01 m at 3 m to
    0.03 m at 8 m), and the memory needs the cells just ahead of the blind spot. ``cells``: the
    points' flat cell indices and inside mask when the caller has them (``spec.cell_of``).
    """
    n = spec.cells
    out = torch.zeros(n * n, dtype=torch.bool, device=points.device)
    h = floor_plane(points, h_l, obstacle_height, max_range)
    if h is None:
        return out
    below = h[(h < 0) & (h > -obstacle_height)]
    if below.numel() < 20:
        return out
    sigma = 1.4826 * float(below.abs().median())
    if cells is None:
        i, j, inside = spec.cell_of(points[:, :2])
        cells = (i * n + j, inside)
    flat, inside = cells
    near = points[:, :2].norm(dim=1) < max_range
    up = inside & near & (h > raised_sigma * sigma) & (points[:, 2] + h_l <= obstacle_height)
    return torch.bincount(flat[up], minlength=n * n) >= min_returns


def floor_plane(points: torch.Tensor, h_l: float, band: float, max_range: float = 10.0) -> torch.Tensor | None:
    """Each return's height (N,) above the sweep's floor plane, or None with fewer than 20 returns
    to fit it. The plane is a least-squares fit to the returns within ``band`` of the nominal floor
    (``z = -h_l``) and ``max_range`` of the LiDAR, refitted once without those more than 2 noise
    sigmas above it (objects)."""
    z = points[:, 2].double() + h_l
    xy = points[:, :2].double()
    near = (z.abs() < band) & (xy.norm(dim=1) < max_range)
    h = None
    for _ in range(2):
        if int(near.sum()) < 20:
            return None
        a = torch.cat((torch.ones_like(z[near, None]), xy[near]), 1)
        coef = torch.linalg.lstsq(a, z[near, None]).solution[:, 0]
        h = z - coef[0] - xy @ coef[1:]
        neg = h[near & (h < 0)]
        sigma = 1.4826 * float(neg.abs().median()) if neg.numel() else 0.0
        near = near & (h < 2 * sigma)
    return h.float()


def check_evidence(obstacle_height: float, l_occ: float, l_free: float, free_height: float) -> None:
    """A ValueError naming the setting unless each is a finite number of the right sign."""
    for name, v, rule, ok in (
        ("obstacle_height", obstacle_height, "> 0", lambda x: x > 0),
        ("l_occ", l_occ, ">= 0", lambda x: x >= 0),
        ("l_free", l_free, "<= 0", lambda x: x <= 0),
        ("free_height", free_height, "> 0", lambda x: x > 0),
    ):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not ok(v):
            raise ValueError(f"memory.{name} must be a finite number {rule}, got {v!r}")


def warp_grid(
    grid: torch.Tensor, spec: GridSpec, past_from_now: np.ndarray, h_l: float, floor: torch.Tensor | None = None
) -> torch.Tensor:
    """A grid (X, Y) of an earlier sweep seen from now: each current cell centre (on the floor) is
    moved by the 4x4 ``past_from_now`` into the earlier LiDAR frame and takes that cell's value
    (nearest cell; 0 outside the earlier grid). ``floor``: :func:`floor_centres` (computed if None)."""
    if floor is None:
        floor = floor_centres(spec, h_l, grid.device)
    m = torch.as_tensor(np.asarray(past_from_now, dtype=np.float64)[:2], device=grid.device)
    p = floor @ m[:, :3].T + m[:, 3]
    i, j, inside = spec.cell_of(p)
    out = grid.reshape(-1)[i * spec.cells + j]
    return torch.where(inside, out, torch.zeros_like(out)).view_as(grid)


def floor_centres(spec: GridSpec, h_l: float, device=None) -> torch.Tensor:
    """The cell centres on the floor in the LiDAR frame (X * Y, 3) float64."""
    c = spec.centres(dtype=torch.float64, device=device).reshape(-1, 2)
    return torch.cat((c, torch.full_like(c[:, :1], -h_l)), 1)


@dataclass
class MemoryGrid:
    """The memory at one time: summed decayed log-odds (X, Y) and the age (s) of each cell's newest
    evidence (``inf`` where none)."""

    log_odds: torch.Tensor
    age: torch.Tensor


class PosedGrids:
    """Grids kept with their time and 4x4 world-from-LiDAR pose over the last ``window`` seconds, and
    warped into the LiDAR frame of a later pose (each from its own grid: no resampling drift). The
    window both memories share (:class:`LidarMemory`, :class:`EvidenceMemory`).

    Args:
        spec: the grid. h_l: LiDAR height (m). window: seconds kept. decay: decay time (s).
    """

    def __init__(self, spec: GridSpec, h_l: float, window: float, decay: float):
        for name, v in (("window", window), ("decay", decay)):
            check_number(f"memory.{name}", v, low=0, above=True)
        self.spec, self.h_l, self.window, self.decay = spec, float(h_l), float(window), float(decay)
        self._items: list[tuple[float, np.ndarray, tuple[torch.Tensor, ...]]] = []
        self._floor: torch.Tensor | None = None

    def __len__(self) -> int:
        return len(self._items)

    def push(self, time: float, pose: np.ndarray, *grids: torch.Tensor, what: str = "sweep") -> None:
        """Keep ``grids`` (X, Y) seen at ``time`` from ``pose``; items must come in time order."""
        if self._items and time < self._items[-1][0]:
            raise ValueError(f"{what} at {time} s is older than the last one ({self._items[-1][0]} s)")
        pose = np.asarray(pose, dtype=np.float64)
        if pose.shape != (4, 4) or not np.isfinite(pose).all():
            raise ValueError(f"pose must be a finite 4x4 matrix, got shape {pose.shape}")
        self._items.append((float(time), pose, grids))
        self._items = [it for it in self._items if it[0] >= time - self.window - 1e-9]

    @property
    def newest(self) -> float:
        """The time of the newest item (``-inf`` when empty)."""
        return self._items[-1][0] if self._items else -math.inf

    def fits(self, time: float) -> bool:
        """An item at ``time`` would be kept: inside the newest item's window, at no kept item's time."""
        return time >= self.newest - self.window - 1e-9 and all(abs(it[0] - time) > 1e-9 for it in self._items)

    def insert(self, time: float, pose: np.ndarray, *grids: torch.Tensor) -> bool:
        """Keep a late item (older than the newest) at its place in time; False (not kept) when it
        does not :meth:`fits`."""
        pose = np.asarray(pose, dtype=np.float64)
        if pose.shape != (4, 4) or not np.isfinite(pose).all():
            raise ValueError(f"pose must be a finite 4x4 matrix, got shape {pose.shape}")
        if not self.fits(time):
            return False
        if time >= self.newest:
            self.push(time, pose, *grids)
        else:
            self._items.insert(bisect.bisect_right([it[0] for it in self._items], time), (float(time), pose, grids))
        return True

    def clear(self) -> None:
        """Forget every item (a clock reset or a relocalisation: their poses no longer relate)."""
        self._items = []

    def warped(self, pose: np.ndarray, time: float) -> Iterator[tuple[float, float, tuple[torch.Tensor, ...]]]:
        """``(age, exp(-age / decay), grids warped to pose)`` of every item at or before ``time`` and
        within the window."""
        if not self._items:
            return
        device = self._items[-1][2][0].device
        if self._floor is None or self._floor.device != device:
            self._floor = floor_centres(self.spec, self.h_l, device)
        now = np.asarray(pose, dtype=np.float64)
        for t, p, grids in self._items:
            a = time - t
            if a < -1e-9 or a > self.window + 1e-9:
                continue
            m = np.linalg.solve(p, now)
            age = max(a, 0.0)
            yield (
                age,
                math.exp(-age / self.decay),
                tuple(warp_grid(g, self.spec, m, self.h_l, self._floor) for g in grids),
            )


MOVED_MEMORY_SETTINGS = {"tau": "decay"}
"""Renamed keys of ``ogm.online.memory`` (``tau`` was also the depth rule's floor tolerance)."""


@dataclass(frozen=True)
class MemorySettings:
    """The LiDAR memory's settings (``ogm.online.memory``), checked once when built; frozen and
    hashable.

    Attributes:
        window: seconds of sweeps kept. decay: the evidence's decay time (s; weights
            ``exp(-age / decay)``). clamp: bound of the summed log-odds.
        obstacle_height, l_occ, l_free, free_height, l_raised, raised_sigma: one sweep's evidence
            (:func:`sweep_log_odds`).
    """

    window: float = 3.0
    decay: float = 1.5
    obstacle_height: float = 0.10
    l_occ: float = 2.0
    l_free: float = -1.0
    free_height: float = 0.15
    clamp: float = 8.0
    l_raised: float = 2.0
    raised_sigma: float = 3.0

    def __post_init__(self):
        for name in ("window", "decay", "clamp"):
            check_number(f"memory.{name}", getattr(self, name), low=0, above=True)
        check_evidence(self.obstacle_height, self.l_occ, self.l_free, self.free_height)
        for name in ("l_raised", "raised_sigma"):
            check_number(f"memory.{name}", getattr(self, name), low=0)

    @classmethod
    def of(cls, settings: MemorySettings | Mapping | None) -> MemorySettings:
        """Settings from a mapping of some of the fields (None: the defaults); an unknown key is a
        ValueError that names it and the known ones (:func:`~fusionnet.checks.settings_of`).

        Example:
            >>> MemorySettings.of({"window": 2.0}).window
            2.0
        """
        return settings_of(cls, settings, "memory", MOVED_MEMORY_SETTINGS)

    def evidence(self) -> dict[str, float]:
        """The keyword arguments of :func:`sweep_log_odds`."""
        return {"obstacle_height": self.obstacle_height, "l_occ": self.l_occ, "l_free": self.l_free,
                "free_height": self.free_height, "l_raised": float(self.l_raised),
                "raised_sigma": float(self.raised_sigma)}  # fmt: skip


class LidarMemory(PosedGrids):
    """Ego-motion-compensated, decaying occupancy evidence of the last ``window`` seconds of sweeps.

    Args:
        spec: the grid. h_l: LiDAR height (m).
        settings: :class:`MemorySettings` (or a mapping of some of its fields; None: the defaults).
    """

    def __init__(self, spec: GridSpec, h_l: float, settings: MemorySettings | Mapping | None = None):
        self.settings = MemorySettings.of(settings)
        super().__init__(spec, h_l, self.settings.window, self.settings.decay)
        self.clamp = float(self.settings.clamp)
        self.sweep_args = self.settings.evidence()

    def add(self, points: torch.Tensor, pose: np.ndarray, time: float) -> torch.Tensor:
        """Add a sweep (its points in its own LiDAR frame, its 4x4 world-from-LiDAR pose) and
        return its log-odds grid. Sweeps must come in time order."""
        if self._items and time < self._items[-1][0]:  # before the sweep's work
            raise ValueError(f"sweep at {time} s is older than the last one ({self._items[-1][0]} s)")
        grid = sweep_log_odds(points, self.h_l, self.spec, **self.sweep_args)
        self.push(time, pose, grid)
        return grid

    def add_late(self, points: torch.Tensor, pose: np.ndarray, time: float) -> bool:
        """Add a sweep that arrived after newer ones, at its own time; False (not kept) outside the
        window or at the time of a sweep already kept."""
        if not self.fits(time):  # before the sweep's work
            return False
        return self.insert(time, pose, sweep_log_odds(points, self.h_l, self.spec, **self.sweep_args))

    def empty(self, device=None) -> MemoryGrid:
        """A memory that knows nothing (log-odds 0, age inf): what a frame of unknown pose gets."""
        n = self.spec.cells
        return MemoryGrid(torch.zeros(n, n, device=device), torch.full((n, n), math.inf, device=device))

    def query(self, pose: np.ndarray, time: float) -> MemoryGrid:
        """The memory in the LiDAR frame of ``pose`` at ``time``, from the sweeps at or before it."""
        n = self.spec.cells
        dev = self._items[-1][2][0].device if self._items else None
        lo = torch.zeros(n, n, dtype=torch.float32, device=dev)
        age = torch.full((n, n), math.inf, dtype=torch.float32, device=dev)
        for a, k, (g,) in self.warped(pose, time):
            lo = lo + k * g
            age = torch.where(g != 0, torch.clamp(age, max=a), age)
        return MemoryGrid(lo.clamp(-self.clamp, self.clamp), age)


class EvidenceMemory(PosedGrids):
    """The decayed mean of a per-cell value over the last ``window`` seconds of frames, moved into
    the current robot frame like :class:`LidarMemory` (the image detector's per-cell logit: an
    error tied to where a pixel lies in the image falls on a new floor cell every frame and
    averages out, an obstacle standing still stays in its cell).

    Args:
        spec: the grid. h_l: LiDAR height (m). window: seconds kept. decay: decay time (s).
    """

    def __init__(self, spec: GridSpec, h_l: float, window: float = 3.0, decay: float = 1.5):
        super().__init__(spec, h_l, window, decay)

    def add(self, total: torch.Tensor, count: torch.Tensor, pose: np.ndarray, time: float) -> None:
        """A frame's per-cell sums and counts (X, Y) of the value, at its 4x4 world-from-LiDAR pose."""
        n = self.spec.cells
        self.push(time, pose, total.view(n, n), count.view(n, n), what="frame")

    def query(self, pose: np.ndarray, time: float) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, weight) (X, Y) at ``pose`` and ``time``: the decay-weighted mean value per cell
        (0 where nothing was seen) and its weight (decayed count)."""
        n = self.spec.cells
        dev = self._items[-1][2][0].device if self._items else None
        s = torch.zeros(n, n, dtype=torch.float32, device=dev)
        w = torch.zeros(n, n, dtype=torch.float32, device=dev)
        for _, k, (total, count) in self.warped(pose, time):
            s = s + k * total
            w = w + k * count
        return torch.where(w > 0, s / w.clamp_min(1e-12), torch.zeros_like(s)), w
