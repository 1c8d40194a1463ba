"""Scene description and vectorised ray casting for the built-in scenarios.

World frame: x forward (the drive direction), y left, z up, floor ``z = 0``. A scene is a floor
plus axis-aligned boxes (walls, furniture), vertical cylinders and spheres. Every primitive has
a semantic label and a material. :func:`cast_rays` intersects a batch of rays with all of them
at once (no Python loop over rays or pixels; one loop over the three primitive kinds).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch

LABELS = {"none": 0, "floor": 1, "wall": 2, "obstacle": 3, "hand": 4, "ball": 5, "window": 6, "hazard": 7}
"""Semantic label ids used in the ground truth."""

TEXTURES = ("plain", "tiles", "grass", "carpet", "paving", "window")


@dataclass
class Material:
    """Surface appearance: base grey ``albedo`` in [0, 1], a procedural ``texture`` and an RGB tint."""

    albedo: float = 0.5
    texture: str = "plain"
    tint: tuple[float, float, float] = (1.0, 1.0, 1.0)
    emission: float = 0.0
    lidar_return: float = 1.0
    """Probability that a LiDAR beam hitting the surface returns (dark, low-reflectivity surfaces
    absorb most of the laser: their returns mostly drop out)."""

    def __post_init__(self):
        if self.texture not in TEXTURES:
            raise ValueError(f"unknown texture {self.texture!r}; known: {TEXTURES}")
        if not 0.0 <= self.albedo <= 1.0:
            raise ValueError(f"albedo must lie in [0, 1], got {self.albedo}")
        if not 0.0 <= self.lidar_return <= 1.0:
            raise ValueError(f"lidar_return must lie in [0, 1], got {self.lidar_return}")


@dataclass
class Box:
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    label: str = "obstacle"
    material: Material = field(default_factory=Material)
    instance: int = 0
    """Hazard instance id in the ground truth (0 = not a scored hazard)."""


@dataclass
class Sphere:
    centre: tuple[float, float, float]
    radius: float
    label: str = "obstacle"
    material: Material = field(default_factory=Material)
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    t0: float = 0.0
    """The sphere is at ``centre`` at time ``t0`` and moves with ``velocity`` (m/s)."""
    active: tuple[float, float] = (-float("inf"), float("inf"))
    """Time window in which the sphere exists (a thrown ball is in the scene only during its flight)."""
    instance: int = 0


@dataclass
class Cylinder:
    centre: tuple[float, float]
    radius: float
    z: tuple[float, float]
    label: str = "obstacle"
    material: Material = field(default_factory=Material)
    instance: int = 0


@dataclass
class Light:
    """A directional light (``direction`` points *from* the light), with an ambient term."""

    direction: tuple[float, float, float] = (0.3, 0.2, -1.0)
    intensity: float = 0.8
    ambient: float = 0.35


@dataclass
class Glare:
    """A bright spot on the floor (sun through a window) that saturates the camera."""

    centre: tuple[float, float]
    radius: float
    gain: float = 2.5


@dataclass
class Scene:
    floor: Material = field(default_factory=lambda: Material(0.5, "tiles"))
    floor_zones: list[tuple[float, Material]] = field(default_factory=list)
    """Floor surface changes: ``(x_start, material)``, the material applies for ``x >= x_start``."""
    boxes: list[Box] = field(default_factory=list)
    spheres: list[Sphere] = field(default_factory=list)
    cylinders: list[Cylinder] = field(default_factory=list)
    light: Light = field(default_factory=Light)
    glare: list[Glare] = field(default_factory=list)
    outdoor: bool = False

    def validate(self) -> None:
        """Raise ``ValueError`` with the offending primitive on malformed geometry."""
        for i, b in enumerate(self.boxes):
            if len(b.lo) != 3 or len(b.hi) != 3 or any(h <= lo for lo, h in zip(b.lo, b.hi, strict=True)):
                raise ValueError(f"box {i} ({b.label}): need lo < hi on every axis, got lo={b.lo}, hi={b.hi}")
        for i, s in enumerate(self.spheres):
            if s.radius <= 0:
                raise ValueError(f"sphere {i} ({s.label}): radius must be positive, got {s.radius}")
        for i, c in enumerate(self.cylinders):
            if c.radius <= 0 or c.z[1] <= c.z[0]:
                raise ValueError(f"cylinder {i} ({c.label}): need radius > 0 and z[0] < z[1]")
        for obj in self.boxes + self.spheres + self.cylinders:
            if obj.label not in LABELS:
                raise ValueError(f"unknown label {obj.label!r}; known: {sorted(LABELS)}")

    def primitives(self) -> list:
        """All primitives in id order: 0 = floor, then boxes, cylinders, spheres (ids from 1)."""
        return ["floor", *self.boxes, *self.cylinders, *self.spheres]


@dataclass
class Hits:
    """Result of :func:`cast_rays` for R rays: distance ``t`` (inf = no hit), primitive ``prim``
    (-1 = none), surface ``normal`` (R, 3) and ``point`` (R, 3)."""

    t: torch.Tensor
    prim: torch.Tensor
    normal: torch.Tensor
    point: torch.Tensor


def _primitive_arrays(scene: Scene, time: float, dt, dev) -> dict:
    """Box corners, cylinder centres / radii / z ranges and sphere centres at ``time`` as tensors."""
    a: dict[str, Any] = {"nb": len(scene.boxes), "nc": len(scene.cylinders), "ns": len(scene.spheres)}
    if a["nb"]:
        a["lo"] = torch.tensor([b.lo for b in scene.boxes], dtype=dt, device=dev)
        a["hi"] = torch.tensor([b.hi for b in scene.boxes], dtype=dt, device=dev)
    if a["nc"]:
        a["cc"] = torch.tensor([c.centre for c in scene.cylinders], dtype=dt, device=dev)
        a["cr"] = torch.tensor([c.radius for c in scene.cylinders], dtype=dt, device=dev)
        a["cz"] = torch.tensor([c.z for c in scene.cylinders], dtype=dt, device=dev)
    if a["ns"]:
        a["sc"] = torch.tensor(
            [[c + v * (time - s.t0) for c, v in zip(s.centre, s.velocity, strict=True)] for s in scene.spheres],
            dtype=dt,
            device=dev,
        )
        a["sr"] = torch.tensor([s.radius for s in scene.spheres], dtype=dt, device=dev)
        a["s_on"] = torch.tensor([s.active[0] <= time <= s.active[1] for s in scene.spheres], device=dev)
    return a


def _box_t(o, d, lo, hi, shared: bool, eps: float, inf):
    """(rays, boxes) entry distances by the slab test (inf where missed)."""
    inv = 1.0 / torch.where(d.abs() < 1e-12, torch.full_like(d, 1e-12), d)
    tnear = tfar = None
    for k in range(3):  # slab test axis by axis on (rays, boxes) arrays; no reductions
        if shared:
            t1 = inv[:, k : k + 1] * (lo[:, k] - o[0, k])[None]
            t2 = inv[:, k : k + 1] * (hi[:, k] - o[0, k])[None]
        else:
            oi = (o[:, k] * inv[:, k])[:, None]
            t1 = torch.addcmul(-oi, inv[:, k : k + 1], lo[None, :, k])
            t2 = torch.addcmul(-oi, inv[:, k : k + 1], hi[None, :, k])
        a, b = torch.minimum(t1, t2), torch.maximum(t1, t2)
        tnear = a if tnear is None else torch.maximum(tnear, a)
        tfar = b if tfar is None else torch.minimum(tfar, b)
    return torch.where((tnear <= tfar) & (tnear > eps), tnear, inf)


def _cylinder_t(o, d, cc, cr, cz, eps: float, inf):
    """(rays, cylinders) distances to the side or the top cap (inf where missed)."""
    ox = o[:, None, 0] - cc[None, :, 0]
    oy = o[:, None, 1] - cc[None, :, 1]
    a = (d[:, 0:1] ** 2 + d[:, 1:2] ** 2).clamp_min(1e-12)
    b = 2 * (ox * d[:, 0:1] + oy * d[:, 1:2])
    disc = b * b - 4 * a * (ox**2 + oy**2 - cr[None] ** 2)
    t_side = (-b - torch.sqrt(disc.clamp_min(0))) / (2 * a)
    z = o[:, None, 2] + t_side * d[:, 2:3]
    side_ok = (disc >= 0) & (t_side > eps) & (z >= cz[None, :, 0]) & (z <= cz[None, :, 1])
    dz = torch.where(d[:, 2:3].abs() < 1e-12, torch.full_like(d[:, 2:3], -1e-12), d[:, 2:3])
    t_cap = (cz[None, :, 1] - o[:, None, 2]) / dz
    cap_ok = (t_cap > eps) & ((ox + t_cap * d[:, 0:1]) ** 2 + (oy + t_cap * d[:, 1:2]) ** 2 <= cr[None] ** 2)
    cap_ok &= d[:, 2:3] < 0
    return torch.minimum(torch.where(side_ok, t_side, inf), torch.where(cap_ok, t_cap, inf))


def _sphere_t(o, d, sc, sr, s_on, eps: float, inf):
    """(rays, spheres) distances to active spheres (inf where missed)."""
    oc = o[:, None, :] - sc[None]
    b = (oc * d[:, None, :]).sum(-1)
    disc = b * b - ((oc * oc).sum(-1) - sr[None] ** 2)
    sq = torch.sqrt(disc.clamp_min(0))
    ts = torch.where(-b - sq > eps, -b - sq, -b + sq)
    return torch.where((disc >= 0) & (ts > eps) & s_on[None], ts, inf)


def _normals(point: torch.Tensor, p_out: torch.Tensor, a: dict) -> torch.Tensor:
    """Surface normals (R, 3) of the winning primitives (floor and misses: +z)."""
    dt, dev = point.dtype, point.device
    nb, nc = a["nb"], a["nc"]
    normal = torch.zeros_like(point)
    normal[:, 2] = 1.0  # floor (and misses)
    m = (p_out >= 1) & (p_out <= nb)
    if nb and m.any():
        k = p_out[m] - 1
        p = point[m]
        dist = torch.cat(((p - a["lo"][k]).abs(), (p - a["hi"][k]).abs()), 1)  # distance to the 6 faces
        f = dist.argmin(1)
        nrm = torch.zeros_like(p)
        nrm.scatter_(1, (f % 3)[:, None], torch.where(f < 3, -1.0, 1.0).to(dt)[:, None])
        normal[m] = nrm
    m = (p_out > nb) & (p_out <= nb + nc)
    if nc and m.any():
        k = p_out[m] - 1 - nb
        p = point[m]
        cc, cr, cz = a["cc"], a["cr"], a["cz"]
        radial = torch.stack((p[:, 0] - cc[k, 0], p[:, 1] - cc[k, 1], torch.zeros_like(p[:, 0])), 1)
        on_cap = (p[:, 2] - cz[k, 1]).abs() < 1e-4
        normal[m] = torch.where(
            on_cap[:, None], torch.tensor([0.0, 0.0, 1.0], dtype=dt, device=dev), radial / cr[k, None]
        )
    m = p_out > nb + nc
    if a["ns"] and m.any():
        k = p_out[m] - 1 - nb - nc
        normal[m] = (point[m] - a["sc"][k]) / a["sr"][k, None]
    return normal


def cast_rays(
    scene: Scene, origins: torch.Tensor, dirs: torch.Tensor, time: float = 0.0, eps: float = 1e-6, chunk: int = 1 << 16
) -> Hits:
    """Nearest intersection of rays with the scene.

    Only the hit distance is computed per (ray, primitive); the surface normal is computed for
    the winning primitive alone.

    Args:
        scene: the scene.
        origins: (R, 3) or (3,) ray origins (world frame).
        dirs: (R, 3) unit directions.
        time: scene time in seconds (moving spheres).
        eps: minimum distance (avoids self-hits of shadow rays).
        chunk: rays per batch (bounds memory at R x primitives).
    """
    dt, dev = dirs.dtype, dirs.device
    R = dirs.shape[0]
    shared = origins.ndim == 1  # one origin for all rays (a camera): box offsets precomputed once
    origins = origins.expand(R, 3)
    a = _primitive_arrays(scene, time, dt, dev)
    inf = torch.tensor(float("inf"), dtype=dt, device=dev)
    t_out = torch.empty(R, dtype=dt, device=dev)
    p_out = torch.empty(R, dtype=torch.long, device=dev)
    for s0 in range(0, R, chunk):  # chunks of rays, each fully vectorised over rays and primitives
        o, d = origins[s0 : s0 + chunk], dirs[s0 : s0 + chunk]
        cands = [torch.where((d[:, 2] < 0) & (o[:, 2] > 0), -o[:, 2] / d[:, 2].clamp(max=-1e-12), inf)[:, None]]
        if a["nb"]:
            cands.append(_box_t(o, d, a["lo"], a["hi"], shared, eps, inf))
        if a["nc"]:
            cands.append(_cylinder_t(o, d, a["cc"], a["cr"], a["cz"], eps, inf))
        if a["ns"]:
            cands.append(_sphere_t(o, d, a["sc"], a["sr"], a["s_on"], eps, inf))
        tbest, ib = torch.cat(cands, 1).min(1)
        t_out[s0 : s0 + chunk] = tbest
        p_out[s0 : s0 + chunk] = torch.where(torch.isinf(tbest), torch.full_like(ib, -1), ib)
    point = origins + t_out.clamp(max=1e6)[:, None] * dirs
    return Hits(t_out, p_out, _normals(point, p_out, a), point)


def primitive_instances(scene: Scene, device=None) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-primitive hazard instance id (0 = none) and LiDAR return probability (length = #primitives)."""
    prims = scene.primitives()
    inst = [0 if p == "floor" else p.instance for p in prims]
    ret = [scene.floor.lidar_return if p == "floor" else p.material.lidar_return for p in prims]
    return torch.tensor(inst, device=device), torch.tensor(ret, device=device)


def primitive_tables(scene: Scene, device=None):
    """Per-primitive label ids, albedo, texture index, tint and emission as tensors (length = #primitives)."""
    prims = scene.primitives()
    labels, albedo, tex, tint, emis = [], [], [], [], []
    for p in prims:
        if p == "floor":
            labels.append(LABELS["floor"])
            m = scene.floor
        else:
            labels.append(LABELS[p.label])
            m = p.material
        albedo.append(m.albedo)
        tex.append(TEXTURES.index(m.texture))
        tint.append(m.tint)
        emis.append(m.emission)
    return (
        torch.tensor(labels, device=device),
        torch.tensor(albedo, device=device),
        torch.tensor(tex, device=device),
        torch.tensor(tint, device=device),
        torch.tensor(emis, device=device),
    )
