"""Occupancy grids on the floor plane (SPEC §4): LiDAR grid, image grid, and grid -> image mask.

Grid frame: the LiDAR frame at the current time (x forward, y left), origin at the LiDAR centre;
``GridSpec`` cells of ``resolution`` metres covering ``size`` x ``size`` metres centred on the
robot. A grid is a tensor of states ``(X, Y)`` int8: ``UNKNOWN = 0``, ``FREE = 1``, ``OCCUPIED = 2``
(cell ``(i, j)`` spans x in ``[-size/2 + i res, ...)`` and y likewise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from fusionnet.checks import check_number
from fusionnet.geometry.camera import CameraModel
from fusionnet.geometry.extrinsics import Extrinsics
from fusionnet.geometry.lidar import lidar_height
from fusionnet.geometry.projection import project_points

UNKNOWN, FREE, OCCUPIED = 0, 1, 2


@dataclass(frozen=True)
class GridSpec:
    """Square grid: ``resolution`` m cells over ``size`` m (default 0.1 m, 20 m: 200 x 200 cells)."""

    resolution: float = 0.1
    size: float = 20.0

    def __post_init__(self):
        check_number("resolution", self.resolution, low=0, above=True)
        check_number("size", self.size, low=0, above=True, high=1e4)
        if self.size < self.resolution:
            raise ValueError(f"invalid grid: resolution {self.resolution} must not exceed size {self.size}")

    @property
    def cells(self) -> int:
        return int(round(self.size / self.resolution))

    def cell_of(self, xy: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Cell indices ``(i, j)`` (long, always inside the grid) of points (..., 2) and a mask of
        those inside it (a NaN or infinite coordinate is outside: every comparison with it is False)."""
        half = self.size / 2
        i = torch.floor((xy[..., 0] + half) / self.resolution)
        j = torch.floor((xy[..., 1] + half) / self.resolution)
        n = self.cells
        inside = (i >= 0) & (i < n) & (j >= 0) & (j < n)
        # indices of outside points are clamped into the grid (NaN to 0), so gathers stay in range
        return i.nan_to_num_(0.0).clamp_(0, n - 1).long(), j.nan_to_num_(0.0).clamp_(0, n - 1).long(), inside

    def centres(self, dtype=torch.float32, device=None) -> torch.Tensor:
        """Cell centres (X, Y, 2) in metres."""
        c = (torch.arange(self.cells, dtype=dtype, device=device) + 0.5) * self.resolution - self.size / 2
        return torch.stack(torch.meshgrid(c, c, indexing="ij"), -1)


def _count(i, j, mask, n, device) -> torch.Tensor:
    out = torch.zeros(n * n, dtype=torch.int32, device=device)
    idx = (i * n + j)[mask]
    return out.index_add_(0, idx, torch.ones_like(idx, dtype=torch.int32)).view(n, n)


def trace_free(
    targets: torch.Tensor,
    reach: torch.Tensor,
    blocked: torch.Tensor,
    spec: GridSpec,
    origin: tuple[float, float] = (0.0, 0.0),
    include_end: torch.Tensor | None = None,
    chunk: int = 4096,
) -> torch.Tensor:
    """Count free observations along rays from ``origin`` towards ``targets``.

    Args:
        targets: (N, 2) ray directions' end points (xy).
        reach: (N,) distance along each ray up to which cells are free (the return's range).
        blocked: (X, Y) bool, cells that stop a ray (occupied).
        include_end: (N,) bool, whether the end cell itself is free (a floor return).

    Returns:
        (X, Y) int32 free counts. Sampling is at half-cell steps; each ray stops at the first
        blocked cell it meets.
    """
    n = spec.cells
    dev = targets.device
    free = torch.zeros(n * n + 1, dtype=torch.int32, device=dev)  # the last bin collects what is not free
    o = torch.tensor(origin, dtype=targets.dtype, device=dev)
    step = spec.resolution / 2
    half, res = spec.size / 2, spec.resolution
    max_t = float(reach.max()) if reach.numel() else 0.0
    max_t = min(max_t, spec.size * math.sqrt(2) / 2 + abs(origin[0]) + abs(origin[1]))
    ts_all = torch.arange(0.0, max_t + step, step, dtype=targets.dtype, device=dev)
    if include_end is None:
        include_end = torch.zeros(targets.shape[0], dtype=torch.bool, device=dev)
    blocked_flat = torch.cat((blocked.reshape(-1), blocked.new_zeros(1)))
    order = torch.argsort(reach)  # chunks of rays of similar reach: each samples only up to its own
    for s in range(0, targets.shape[0], chunk):  # samples along rays are vectorised
        idx = order[s : s + chunk]
        tg, rc, ie = targets[idx], reach[idx], include_end[idx]
        d = tg - o
        dn = d / torch.linalg.vector_norm(d, dim=1, keepdim=True).clamp_min(1e-9)
        ts = ts_all[: int(torch.searchsorted(ts_all, rc.max()))]  # samples at or past the reach count for nothing
        # the cells of the samples o + dn t (the arithmetic of GridSpec.cell_of, per axis; a
        # non-finite sample fails the range tests), as flat indices, n * n outside the grid
        ci = torch.floor((o[0] + dn[:, 0:1] * ts[None]).add_(half).div_(res))
        cj = torch.floor((o[1] + dn[:, 1:2] * ts[None]).add_(half).div_(res))
        inside = (ci >= 0) & (ci < n) & (cj >= 0) & (cj < n)
        if n * n < 1 / torch.finfo(ci.dtype).eps:  # flat indices exact in the samples' dtype
            cell = torch.where(inside, ci.mul_(n).add_(cj), float(n * n)).long()
        else:
            cell = torch.where(inside, ci.long() * n + cj.long(), n * n)
        hit_block = blocked_flat[cell]
        # the samples are ascending, so each comparison with a ray's reach is one with an index: the
        # samples before the return (t < reach) and before its last half cell (t < reach - step),
        # the only ones that count for a ray whose end cell is not free (NaN reach: none)
        k = torch.arange(ts.numel(), device=dev)[None]
        n_before = torch.searchsorted(ts, rc).masked_fill_(rc.isnan(), 0)
        n_inner = torch.searchsorted(ts, rc - step).masked_fill_(rc.isnan(), 0)
        # a ray stops from its first blocked sample before the last half cell on (argmax: first True)
        halt = hit_block & (k < n_inner[:, None])
        first = torch.where(halt.any(1), halt.to(torch.uint8).argmax(1), ts.numel())
        ok = (k < torch.minimum(torch.where(ie, n_before, n_inner), first)[:, None]) & ~hit_block
        free += torch.bincount(torch.where(ok, cell, n * n).reshape(-1), minlength=n * n + 1).to(torch.int32)
        # a floor return's own cell is free too (unless something blocks it)
        ei, ej, ein = spec.cell_of(tg)
        free[:-1] += _count(ei, ej, ein & ie & ~blocked[ei, ej], n, dev).reshape(-1)
    return free[:-1].view(n, n)


def lidar_grid(
    points: torch.Tensor, h_l: float, spec: GridSpec | None = None, obstacle_height: float = 0.10
) -> torch.Tensor:
    """LiDAR occupancy grid (SPEC §4 item 3).

    A return higher than ``obstacle_height`` above the floor (``z + h_l``) occupies its cell,
    whatever its height (an airborne hand is flattened onto the floor); cells along each ray up to
    the first occupied cell are free; the rest is unknown. Non-finite returns are ignored.

    Args:
        points: (N, 3) in the LiDAR frame (already motion-compensated to one time if accumulated).

    Returns:
        (X, Y) int8 states.
    """
    spec = spec or GridSpec()
    if points.ndim != 2 or points.shape[-1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {tuple(points.shape)}")
    h_l = lidar_height(h_l)
    pts = points[torch.isfinite(points).all(1)].float()
    n = spec.cells
    state = torch.zeros(n, n, dtype=torch.int8, device=points.device)
    if pts.shape[0] == 0:
        return state
    high = pts[:, 2] + h_l > obstacle_height
    i, j, inside = spec.cell_of(pts[:, :2])
    occ = _count(i, j, inside & high, n, points.device) > 0
    rng = torch.linalg.vector_norm(pts[:, :2], dim=1)
    free = trace_free(pts[:, :2], rng, occ, spec, include_end=~high)
    state[free > 0] = FREE
    state[occ] = OCCUPIED
    return state


def floor_points(
    camera: CameraModel, extrinsics: Extrinsics, h_l: float, dtype=torch.float32, device=None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Where each pixel's ray meets the floor, in the LiDAR frame: ``xy`` (H, W, 2) and a mask of
    pixels whose ray goes down to the floor (H, W)."""
    h_l = lidar_height(h_l)
    inv = extrinsics.inverse().matrix.to(dtype=dtype, device=device)
    rays = camera.rays(dtype, device) @ inv[:3, :3].T  # directions in the LiDAR frame
    c = inv[:3, 3]  # camera centre in the LiDAR frame
    down = rays[..., 2] < -1e-6
    s = (-h_l - c[2]) / torch.where(down, rays[..., 2], -torch.ones_like(rays[..., 2]))
    xy = c[:2] + rays[..., :2] * s[..., None]
    return xy, down & (s > 0)


def image_grid(
    not_free: torch.Tensor,
    camera: CameraModel,
    extrinsics: Extrinsics,
    h_l: float,
    spec: GridSpec | None = None,
) -> torch.Tensor:
    """Image occupancy grid (SPEC §4 item 4) by inverse perspective mapping.

    Every cell centre on the floor is projected into the image; the cell takes the detector's
    answer at that pixel: not-free pixels become obstacles at floor level (OCCUPIED), free pixels
    FREE; cells outside the field of view stay UNKNOWN. (Mapping cells to pixels, rather than
    pixels to cells, leaves no gaps between image rows far away.)

    Args:
        not_free: (H, W) bool from the image detector.

    Returns:
        (X, Y) int8 states.
    """
    spec = spec or GridSpec()
    if not_free.shape != (camera.height, camera.width):
        raise ValueError(f"mask {tuple(not_free.shape)} does not match the camera ({camera.height}, {camera.width})")
    n = spec.cells
    c = spec.centres(device=not_free.device).reshape(-1, 2)
    pts = torch.cat((c, torch.full_like(c[:, :1], -h_l)), 1)  # cell centres on the floor, LiDAR frame

    pr = project_points(pts, camera, extrinsics)
    state = torch.zeros(n * n, dtype=torch.int8, device=not_free.device)
    v = pr.valid
    nf = not_free[pr.row[v], pr.col[v]]
    state[v] = torch.where(nf, torch.tensor(OCCUPIED, dtype=torch.int8), torch.tensor(FREE, dtype=torch.int8))
    return state.view(n, n)


def image_log_odds(
    prob_not_free: torch.Tensor,
    camera: CameraModel,
    extrinsics: Extrinsics,
    h_l: float,
    spec: GridSpec | None = None,
    clamp: float = 4.0,
) -> torch.Tensor:
    """Per-cell occupancy log-odds from the image detector's calibrated probabilities (inverse
    perspective mapping as :func:`image_grid`): ``logit(P(not free))`` at the cell's pixel, clamped
    to ``+-clamp``; 0 (no evidence) outside the field of view. A hesitant detector (p ~ 0.5) votes ~0."""
    spec = spec or GridSpec()
    if prob_not_free.shape != (camera.height, camera.width):
        raise ValueError(
            f"probabilities {tuple(prob_not_free.shape)} do not match the camera ({camera.height}, {camera.width})"
        )

    n = spec.cells
    c = spec.centres(device=prob_not_free.device).reshape(-1, 2)
    pr = project_points(torch.cat((c, torch.full_like(c[:, :1], -h_l)), 1), camera, extrinsics)
    out = torch.zeros(n * n, dtype=torch.float32, device=prob_not_free.device)
    p = prob_not_free[pr.row[pr.valid], pr.col[pr.valid]].float().clamp(1e-6, 1 - 1e-6)
    out[pr.valid] = torch.logit(p).clamp(-clamp, clamp)
    return out.view(n, n)


SIGHT_LINE_BYTES = 256 * 2**20
"""Largest table of lines of sight kept per grid (the default 200 x 200 grid needs ~45 MB); finer
grids compute theirs chunk by chunk on every call instead."""


def _line_chunks(spec: GridSpec, origin: tuple[float, float], device, chunk: int = 8192):
    """``(start, lines)`` per chunk of cells: the flat indices of the cells each cell's line of sight
    from ``origin`` samples (half-cell steps, strictly before the cell itself), padded with the
    sentinel ``n * n``; (chunk, K) int32."""
    n = spec.cells
    centres = spec.centres(device=device).reshape(-1, 2)
    o = torch.tensor(origin, dtype=centres.dtype, device=device)
    d = centres - o
    dist = torch.linalg.vector_norm(d, dim=1)
    step = spec.resolution / 2
    ts = torch.arange(0.0, float(dist.max()) + step, step, dtype=centres.dtype, device=device)
    for s in range(0, centres.shape[0], chunk):
        dd, dl = d[s : s + chunk], dist[s : s + chunk]
        pts = o + dd[:, None, :] / dl.clamp_min(1e-9)[:, None, None] * ts[None, :, None]
        i, j, inside = spec.cell_of(pts)
        before = ts[None] < dl[:, None] - spec.resolution * 0.75  # strictly before the cell itself
        yield s, torch.where(inside & before, i * n + j, n * n).to(torch.int32)


@dataclass(frozen=True)
class SightLines:
    """The lines of sight of every cell (:func:`_line_chunks`), rows sorted by their length:
    ``table`` (n * n, K) int32 with ``table[r]`` the line of cell ``order[r]``, and ``chunks``
    ``(start, stop, width)``: rows ``start:stop`` have no entry past column ``width`` (only the
    sentinel), so a chunk gathers ``width`` columns, not K."""

    table: torch.Tensor
    order: torch.Tensor
    chunks: tuple[tuple[int, int, int], ...]


def _sight_lines(spec: GridSpec, origin: tuple[float, float], device, chunk: int = 8192) -> SightLines | None:
    """The :class:`SightLines` of a grid, built once per grid, origin and device and kept (they
    depend on nothing else), or None when the table would exceed ``SIGHT_LINE_BYTES``."""
    key = (spec.resolution, spec.size, float(origin[0]), float(origin[1]), str(device))
    if key in _SIGHT_LINES:
        return _SIGHT_LINES[key]
    n = spec.cells
    reach = math.hypot(spec.size / 2 + abs(origin[0]), spec.size / 2 + abs(origin[1]))
    if n * n * (reach / (spec.resolution / 2) + 2) * 4 > SIGHT_LINE_BYTES:
        return None
    lines = torch.cat([c for _, c in _line_chunks(spec, origin, device)])
    real = lines < n * n
    cols = torch.arange(lines.shape[1], device=device)
    width = torch.where(real, cols + 1, 0).amax(1)  # one past each row's last real entry
    width, order = torch.sort(width, stable=True)
    table = lines[order, : max(int(width[-1]), 1)].contiguous()
    bounds = [(s, min(s + chunk, n * n)) for s in range(0, n * n, chunk)]
    sl = SightLines(table, order, tuple((a, b, int(width[b - 1])) for a, b in bounds))
    if len(_SIGHT_LINES) >= 8:  # a handful of grids per process at most
        _SIGHT_LINES.clear()
    _SIGHT_LINES[key] = sl
    return sl


_SIGHT_LINES: dict[tuple, SightLines] = {}


def visibility_cut(state: torch.Tensor, spec: GridSpec, origin: tuple[float, float] = (0.0, 0.0)) -> torch.Tensor:
    """Free cells behind the first occupied cell on the line from ``origin`` become unknown (the
    nearest obstacle on each ray wins; obstacles stay obstacles). Vectorised over all cells
    (half-cell samples along each line; the lines are precomputed per grid by :func:`_sight_lines`,
    sorted by length, so a call is a gather of each chunk's longest line only)."""
    n = spec.cells
    occ = torch.cat(((state == OCCUPIED).reshape(-1), torch.zeros(1, dtype=torch.bool, device=state.device)))
    flat = state.reshape(-1)
    hidden = torch.zeros(n * n, dtype=torch.bool, device=state.device)
    sl = _sight_lines(spec, origin, state.device)
    if sl is None:  # too fine a grid to keep the table: the same lines, computed per call
        for s, lines in _line_chunks(spec, origin, state.device):
            hidden[s : s + lines.shape[0]] = occ[lines.long()].any(1)
    else:
        for a, b, w in sl.chunks:
            hidden[sl.order[a:b]] = occ[sl.table[a:b, :w]].any(1)
    out = torch.where(hidden & (flat == FREE), torch.zeros_like(flat), flat)
    return out.view(n, n)


def grid_to_mask(
    state: torch.Tensor,
    camera: CameraModel,
    extrinsics: Extrinsics,
    h_l: float,
    spec: GridSpec | None = None,
) -> torch.Tensor:
    """Free-space mask (H, W) of a grid: a pixel is free when its ray meets the floor in a FREE cell."""
    spec = spec or GridSpec()
    xy, down = floor_points(camera, extrinsics, h_l, device=state.device)
    i, j, inside = spec.cell_of(xy)
    return down & inside & (state[i, j] == FREE)
