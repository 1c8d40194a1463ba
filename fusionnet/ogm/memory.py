"""LiDAR memory (SPEC §4 item 8): the evidence of the last ``window`` seconds of sweeps, moved into
the current robot frame by the trajectory's poses, decaying with age.

Each sweep gives per-cell occupancy log-odds (:func:`sweep_log_odds`): ``l_occ`` where a return
stands higher than ``obstacle_height`` above the floor, and free evidence ``l_free`` scaled by the
beam coverage (:func:`fusionnet.ogm.coverage.pass_height`: full where a beam grazed the floor,
nothing where it passed ``free_height`` or more above it). :class:`LidarMemory` keeps the sweeps'
grids with their poses and, asked at a time and pose, warps each into the current frame (nearest
cell, no resampling drift: every sweep is warped from its own grid) and sums them weighted by
``exp(-age / tau)``. A static box seen in the beam band stays known as the robot drives up to it
and it enters the blind spot; a ball that rolled on leaves evidence that fades within a few
``tau`` (and is overwritten at once where the beams see the floor it left). Causal: a query sees
only sweeps at or before its time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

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
) -> torch.Tensor:
    """One sweep's occupancy log-odds per cell (X, Y) float32 (positive: occupied).

    Occupied cells (a return higher than ``obstacle_height``) get ``l_occ``; the others get
    ``l_free * max(0, 1 - pass_height / free_height)``, 0 where no beam passed low enough.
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
    return torch.where(occ.view(n, n), torch.full_like(free, l_occ), free)


def check_evidence(obstacle_height: float, l_occ: float, l_free: float, free_height: float) -> None:
    """A ValueError naming the setting unless each is a finite number of the right sign."""
    for name, v, rule, ok in (
        ("obstacle_height", obstacle_height, "> 0", lambda x: x > 0),
        ("l_occ", l_occ, ">= 0", lambda x: x >= 0),
        ("l_free", l_free, "<= 0", lambda x: x <= 0),
        ("free_height", free_height, "> 0", lambda x: x > 0),
    ):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not ok(v):
            raise ValueError(f"memory {name} must be a finite number {rule}, got {v!r}")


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


class LidarMemory:
    """Ego-motion-compensated, decaying occupancy evidence of the last ``window`` seconds of sweeps.

    Args:
        spec: the grid. h_l: LiDAR height (m). window: seconds of sweeps kept. tau: decay time (s).
        clamp: bound of the summed log-odds. Other arguments: :func:`sweep_log_odds`.
    """

    def __init__(
        self,
        spec: GridSpec,
        h_l: float,
        window: float = 3.0,
        tau: float = 1.5,
        obstacle_height: float = 0.10,
        l_occ: float = 2.0,
        l_free: float = -1.0,
        free_height: float = 0.15,
        clamp: float = 8.0,
    ):
        for name, v in (("window", window), ("tau", tau), ("clamp", clamp)):
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"memory {name} must be a positive number, got {v!r}")
        check_evidence(obstacle_height, l_occ, l_free, free_height)
        self.spec, self.h_l = spec, float(h_l)
        self.window, self.tau, self.clamp = float(window), float(tau), float(clamp)
        self.sweep_args = {"obstacle_height": obstacle_height, "l_occ": l_occ, "l_free": l_free}
        self.sweep_args["free_height"] = free_height
        self._sweeps: list[tuple[float, np.ndarray, torch.Tensor]] = []
        self._floor: torch.Tensor | None = None

    def __len__(self) -> int:
        return len(self._sweeps)

    def add(self, points: torch.Tensor, pose: np.ndarray, time: float) -> torch.Tensor:
        """Add a sweep (its points in its own LiDAR frame, its 4x4 world-from-LiDAR pose) and
        return its log-odds grid. Sweeps must come in time order."""
        if self._sweeps and time < self._sweeps[-1][0]:
            raise ValueError(f"sweep at {time} s is older than the last one ({self._sweeps[-1][0]} s)")
        pose = np.asarray(pose, dtype=np.float64)
        if pose.shape != (4, 4) or not np.isfinite(pose).all():
            raise ValueError(f"pose must be a finite 4x4 matrix, got shape {pose.shape}")
        grid = sweep_log_odds(points, self.h_l, self.spec, **self.sweep_args)
        self._sweeps.append((float(time), pose, grid))
        self._sweeps = [s for s in self._sweeps if s[0] >= time - self.window - 1e-9]
        return grid

    def query(self, pose: np.ndarray, time: float) -> MemoryGrid:
        """The memory in the LiDAR frame of ``pose`` at ``time``, from the sweeps at or before it."""
        n = self.spec.cells
        dev = self._sweeps[-1][2].device if self._sweeps else None
        lo = torch.zeros(n, n, dtype=torch.float32, device=dev)
        age = torch.full((n, n), math.inf, dtype=torch.float32, device=dev)
        now = np.asarray(pose, dtype=np.float64)
        if self._floor is None or self._floor.device != lo.device:
            self._floor = floor_centres(self.spec, self.h_l, lo.device)
        for t, p, grid in self._sweeps:
            a = time - t
            if a < -1e-9 or a > self.window + 1e-9:
                continue
            g = warp_grid(grid, self.spec, np.linalg.solve(p, now), self.h_l, self._floor)
            lo = lo + math.exp(-max(a, 0.0) / self.tau) * g
            age = torch.where(g != 0, torch.clamp(age, max=max(a, 0.0)), age)
        return MemoryGrid(lo.clamp(-self.clamp, self.clamp), age)
