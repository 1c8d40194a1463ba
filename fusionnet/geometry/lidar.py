"""Spinning LiDAR models and the polar <-> Cartesian conversion of SPEC §1.

A return is ``(d, beta, gamma_l)``: range, latitude (positive *below* the horizon) and
longitude (positive to the left). In the LiDAR frame (x forward, y left, z up)::

    x = d cos(beta) cos(gamma_l),  y = d cos(beta) sin(gamma_l),  z = -d sin(beta)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import torch

from fusionnet.geometry._checks import check_points
from fusionnet.geometry.extrinsics import PAPER_RIG


def polar_to_cartesian(d: torch.Tensor, beta: torch.Tensor, gamma_l: torch.Tensor) -> torch.Tensor:
    """LiDAR returns to points in the LiDAR frame.

    Args:
        d: ranges in metres, shape (...).
        beta: latitude in radians, positive below the horizon, broadcastable to ``d``.
        gamma_l: longitude in radians, positive to the left, broadcastable to ``d``.

    Returns:
        Points of shape (..., 3).

    Example:
        >>> p = polar_to_cartesian(torch.tensor(2.0), torch.tensor(0.0), torch.tensor(math.pi / 2))
        >>> torch.allclose(p, torch.tensor([0.0, 2.0, 0.0]), atol=1e-6)
        True
    """
    d, beta, gamma_l = torch.broadcast_tensors(d, beta, gamma_l)
    cb = torch.cos(beta)
    return torch.stack((d * cb * torch.cos(gamma_l), d * cb * torch.sin(gamma_l), -d * torch.sin(beta)), -1)


def cartesian_to_polar(points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Inverse of :func:`polar_to_cartesian`.

    Args:
        points: shape (..., 3) in the LiDAR frame.

    Returns:
        ``(d, beta, gamma_l)``, each of shape (...). The origin maps to ``(0, 0, 0)``.
    """
    check_points(points)
    x, y, z = points.unbind(-1)
    d = torch.linalg.vector_norm(points, dim=-1)
    beta = torch.atan2(-z, torch.hypot(x, y))
    gamma = torch.atan2(y, x)
    return d, beta, gamma


@dataclass(frozen=True)
class LidarModel:
    """A spinning multi-beam LiDAR.

    Attributes:
        name: model name.
        elevations_deg: beam elevations in degrees, positive *up* (datasheet convention),
            one per ring, ordered by ring index. Latitude is ``beta = -elevation``.
        azimuth_step_deg: horizontal angular step.
        max_range: metres; returns beyond are dropped.
        range_noise: one-sigma range noise in metres.
        mount_height: height of the LiDAR centre above the floor (``H_L``), metres.
    """

    name: str
    elevations_deg: tuple[float, ...]
    azimuth_step_deg: float = 0.1
    max_range: float = 100.0
    range_noise: float = 0.03
    mount_height: float = PAPER_RIG["h_l"]
    min_range: float = 0.3
    extra: dict = field(default_factory=dict, compare=False)

    @property
    def n_beams(self) -> int:
        return len(self.elevations_deg)

    @property
    def n_azimuth(self) -> int:
        return int(round(360.0 / self.azimuth_step_deg))

    def beam_latitudes(self, dtype: torch.dtype = torch.float32, device=None) -> torch.Tensor:
        """Latitude ``beta`` (radians, positive below the horizon) of each ring, shape (R,)."""
        e = torch.tensor(self.elevations_deg, dtype=dtype, device=device)
        return -torch.deg2rad(e)

    def scan_angles(self, dtype: torch.dtype = torch.float32, device=None) -> tuple[torch.Tensor, torch.Tensor]:
        """All beam directions of one sweep: ``(beta, gamma_l)`` each of shape (R, A)."""
        beta = self.beam_latitudes(dtype, device)
        gamma = torch.arange(self.n_azimuth, dtype=dtype, device=device) * math.radians(self.azimuth_step_deg)
        gamma = torch.remainder(gamma + math.pi, 2 * math.pi) - math.pi
        return torch.broadcast_tensors(beta[:, None], gamma[None, :])

    def blind_spot_range(self, object_height: float = 0.0) -> float:
        """Horizontal distance below which an object of ``object_height`` is missed by the lowest beam."""
        low = -min(self.elevations_deg)
        if low <= 0:
            return 0.0
        return max(self.mount_height - object_height, 0.0) / math.tan(math.radians(low))

    def ring_of(self, points: torch.Tensor) -> torch.Tensor:
        """Nearest ring index (long, shape (...)) of points in the LiDAR frame, from their elevation.

        Used for formats that store no ring (KITTI HDL-64E).
        """
        _, beta, _ = cartesian_to_polar(points)
        elev = -torch.rad2deg(beta)
        table = torch.tensor(self.elevations_deg, dtype=points.dtype, device=points.device)
        return (elev[..., None] - table).abs().argmin(-1)


VLP16 = LidarModel("VLP-16", tuple(float(e) for e in range(-15, 16, 2)))
"""Velodyne VLP-16: 16 beams, -15..+15 degrees in 2-degree steps (SPEC §1). Rings are ordered by
elevation here; the sensor's own firing order interleaves them."""


def lidar_height(h_l) -> float:
    """``h_l``, the LiDAR's height above the floor, as a float: checked, because nothing that needs
    it has a default (the paper's 0.61 m on another rig is a wrong answer, not an error).

    Example:
        >>> lidar_height(1.73)
        1.73
    """
    try:
        v = None if isinstance(h_l, bool | str | bytes) else float(h_l)
    except (TypeError, ValueError):
        v = None
    if v is None or not math.isfinite(v) or v <= 0:
        raise ValueError(f"the LiDAR height h_l must be a positive number of metres above the floor, got {h_l!r}")
    return v


def blind_spot_range(h_l: float, lidar: LidarModel = VLP16) -> float:
    """The floor radius (m) ``lidar``'s lowest beam misses when mounted ``h_l`` above the floor.

    Example:
        >>> round(blind_spot_range(0.61), 3), round(blind_spot_range(1.22), 3)  # the paper's rig, twice as high
        (2.277, 4.553)
    """
    return replace(lidar, mount_height=lidar_height(h_l)).blind_spot_range()


HDL32E = LidarModel(
    "HDL-32E",
    tuple(-30.67 + i * (41.33 / 31) for i in range(32)),
    azimuth_step_deg=0.16,
    max_range=100.0,
    range_noise=0.02,
    mount_height=1.84,
)
"""Velodyne HDL-32E: 32 beams evenly spaced over -30.67..+10.67 degrees."""

HDL64E = LidarModel(
    "HDL-64E",
    tuple([2.0 - i * (10.33 / 31) for i in range(32)][::-1] + [-8.33 - i * (16.5 / 31) for i in range(1, 33)][::-1]),
    azimuth_step_deg=0.08,
    max_range=120.0,
    range_noise=0.02,
    mount_height=1.73,
)
"""Velodyne HDL-64E (KITTI): 64 beams, upper block +2..-8.33 deg, lower block -8.33..-24.8 deg
(nominal; real units vary by a fraction of a degree, so KITTI rings are best found by
:func:`fusionnet.geometry.estimate_rings`)."""

LIDAR_MODELS = {"vlp16": VLP16, "hdl32e": HDL32E, "hdl64e": HDL64E}


def get_lidar_model(name: str) -> LidarModel:
    """Look a preset up by name (``vlp16``, ``hdl32e``, ``hdl64e``)."""
    key = name.lower().replace("-", "").replace("_", "")
    if key not in LIDAR_MODELS:
        raise ValueError(f"unknown LiDAR model {name!r}; known: {sorted(LIDAR_MODELS)}")
    return LIDAR_MODELS[key]


def estimate_rings(
    points: torch.Tensor, n_rings: int | str | None = "auto", method: str = "elevation", start_deg: float = 0.0
) -> torch.Tensor:
    """Ring index per point (0 = lowest beam), for clouds that store none.

    Methods:
        ``elevation``: the elevation histogram (0.02-degree bins) is split at its gaps: the
            ``n_rings - 1`` largest, or with ``n_rings="auto"`` every gap of at least 0.1 degree.
            Works for sensors whose beams have distinct, stable elevations (VLP-16, HDL-32E).
        ``scan``: the cloud is in firing order, one ring after another, each starting at the
            azimuth ``start_deg`` (KITTI's HDL-64E ``.bin``: 0, straight ahead): a new ring starts
            where the forward sweep of the azimuth between two consecutive points passes
            ``start_deg``, which also holds in a cloud cropped to the camera's view (the sweep
            jumps across the part cut away). Rings are then numbered from the lowest.

    Args:
        points: (N, 3) in the LiDAR frame, all finite.
        n_rings: number of beams, or ``"auto"`` / None to count the rings present (a cloud cropped
            to the camera keeps only some of the sensor's beams).
        method: ``elevation`` or ``scan``.
        start_deg: ``scan``: the azimuth where the sensor starts a ring.

    Returns:
        (N,) long ring index in ``[0, rings found)``.

    Raises:
        NotRings: an ``n_rings`` other than the rings found (``scan``) or more than the distinct
            elevations (``elevation``); points that do not form rings at all (``elevation``:
            several sensors merged into one cloud, so that each ring's elevation spread exceeds
            half the spacing between rings).
        ValueError: non-finite points, a bad ``n_rings`` or ``method``.
    """
    check_points(points)
    if points.ndim != 2:
        raise ValueError(f"points must have shape (N, 3), got {tuple(points.shape)}")
    auto = n_rings is None or n_rings == "auto"
    if not auto and (isinstance(n_rings, bool) or not isinstance(n_rings, int) or n_rings < 1):
        raise ValueError(f"n_rings must be a positive integer or 'auto', got {n_rings!r}")
    if points.shape[0] == 0:
        return torch.zeros(0, dtype=torch.long, device=points.device)
    if not torch.isfinite(points).all():
        raise ValueError(
            f"{int((~torch.isfinite(points).all(1)).sum())} of {points.shape[0]} points are NaN/inf: "
            "drop them before estimating rings (readers do)"
        )
    _, beta, _ = cartesian_to_polar(points.double())
    elev = -torch.rad2deg(beta)
    if method == "scan":  # the firing order decides; elevations of one HDL-64E ring spread ~0.4 deg
        return _scan_segments(points, None if auto else int(n_rings), start_deg)
    if method != "elevation":
        raise ValueError(f"unknown ring estimation method {method!r}; use 'elevation' or 'scan'")
    ring = _elevation_clusters(elev, None if auto else int(n_rings))
    _check_rings(elev, ring)
    return ring


class NotRings(ValueError):
    """The points do not form the rings asked for (a LiDAR without a ring structure, merged sensors,
    a cloud not in firing order): callers that can do without rings (elevation bands) catch this, and
    only this; a bad argument stays a plain ValueError."""


def _scan_segments(points: torch.Tensor, n_rings: int | None, start_deg: float = 0.0) -> torch.Tensor:
    yaw = torch.atan2(points[:, 1].double(), points[:, 0].double())
    step = torch.remainder(yaw[1:] - yaw[:-1] + math.pi, 2 * math.pi) - math.pi  # wrapped azimuth step
    # the azimuth sweeps forward (counter-clockwise); between two consecutive points it covers
    # `arc` (a small backward jitter covers nothing, a jump back of more than 0.05 rad is the sweep
    # going round out of the cropped view); a ring starts when the sweep passes the start azimuth
    arc = torch.where(step >= 0, step, torch.where(step < -0.05, step + 2 * math.pi, torch.zeros_like(step)))
    to_start = torch.remainder(math.radians(start_deg) - yaw[:-1], 2 * math.pi)
    split = (to_start > 0) & (to_start <= arc + 1e-9)  # 1e-9: the wrap above rounds
    seg = torch.cat((torch.zeros(1, dtype=torch.long, device=points.device), torch.cumsum(split.long(), 0)))
    found = int(seg[-1]) + 1
    if n_rings is not None and found != n_rings:
        raise NotRings(
            f"scan-order ring estimation found {found} rings, expected {n_rings} "
            "(is the cloud in firing order? for a cloud cropped to the camera, count the rings: "
            "fusionnet-import --rings auto, or data.rings.n=auto)"
        )
    _, beta_all, _ = cartesian_to_polar(points.double())
    elev = -beta_all
    sums = torch.zeros(found, dtype=elev.dtype, device=elev.device).index_add_(0, seg, elev)
    mean = sums / torch.bincount(seg, minlength=found).clamp_min(1)  # mean elevation per segment
    rank = torch.argsort(torch.argsort(mean))
    return rank[seg]


def _elevation_clusters(elev: torch.Tensor, n_rings: int | None) -> torch.Tensor:
    bins = 0.02
    idx = torch.floor((elev - elev.min()) / bins).long()
    counts = torch.bincount(idx)
    occupied = torch.nonzero(counts > max(2, int(0.05 * counts.float().mean().item()))).squeeze(1)
    if occupied.numel() == 0:
        raise NotRings(f"cannot find rings in {elev.numel()} points: no elevation is hit by more than 2")
    gaps = occupied[1:] - occupied[:-1]
    if n_rings is None:
        cut = torch.nonzero(gaps >= round(0.1 / bins)).squeeze(1)
    else:
        if occupied.numel() < n_rings:
            raise NotRings(f"cannot find {n_rings} rings: only {occupied.numel()} distinct elevations")
        cut = torch.topk(gaps, n_rings - 1).indices.sort().values
    # boundary elevations: midway across each chosen gap
    bounds = (occupied[cut] + occupied[cut + 1]).double() * 0.5 * bins + elev.min()
    return torch.bucketize(elev, bounds).clamp_(0, bounds.numel())


def _check_rings(elev: torch.Tensor, ring: torch.Tensor) -> None:
    """Refuse a split whose rings are not rings: more than 10 % of the points lie farther than a
    quarter of the ring spacing from their ring's median elevation (one sensor: ~0 %)."""
    n = int(ring.max()) + 1
    if n < 2:
        if elev.numel() > 100 and float(elev.max() - elev.min()) > 1.0:
            raise NotRings(
                f"the {elev.numel()} points span {float(elev.max() - elev.min()):.1f} degrees of elevation "
                "but form one ring (merged sensors, or a cloud with no beam structure?): store a ring field"
            )
        return
    # per-ring (lower) median elevation in one sort: by ring, then elevation (spans < 1e4 degrees)
    order = torch.argsort(ring.to(elev.dtype) * 1e4 + (elev - elev.min()))
    counts = torch.bincount(ring, minlength=n)
    mid = (torch.cumsum(counts, 0) - counts + (counts - 1).clamp_min(0) // 2).clamp_max(elev.numel() - 1)
    med = torch.where(counts > 0, elev[order][mid], elev.new_tensor(math.nan))
    centres = med[torch.isfinite(med)].sort().values
    spacing = float((centres[1:] - centres[:-1]).median())
    off = float(((elev - med[ring]).abs() > 0.25 * spacing).double().mean())
    if off > 0.1:
        raise NotRings(
            f"the points do not form {n} rings: {100 * off:.0f} % lie more than a quarter of the ring spacing "
            f"({spacing:.2f} deg) from their ring's elevation (merged sensors?): store a ring field"
        )
