"""Hazards placed in the built-in scenarios by the rendering seed: what each sensor misses.

Every scenario gets two low obstacles on the driving path (kinds fixed per scenario: a box, a
cable strip, a kerb strip or a toy, 0.03-0.30 m high) which the robot approaches until they lie
inside the LiDAR's blind spot (below the lowest beam, where no return reaches them), and one dark,
low-reflectivity box whose LiDAR returns mostly drop out. Scenario 6 replaces the thrown ball by a
ball rolling slowly across the path (in view for about 3-5 s of the drive) and scenario 5 keeps its
airborne hand. Positions, sizes and times are drawn from the seed; kinds and counts are fixed.
Each hazard has an instance id (1, 2, ...) in the ground truth and is excluded from the free mask.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from fusionnet.data.sim.scene import Box, Material, Sphere

LOW_KINDS = {1: ("low_box", "cable"), 2: ("toy", "kerb"), 3: ("cable", "low_box"), 4: ("low_box", "toy"),
             5: ("kerb", "toy"), 6: ("toy", "cable")}  # fmt: skip
"""The two low obstacles of each scenario."""

LIDAR_HZ = 5.0
LOWEST_BEAM_DEG = 15.0  # VLP-16: -15 degrees


@dataclass
class Hazard:
    """One scored hazard: instance id, kind, semantic label, axis-aligned bounds (world, m) at its
    event time, and the times worth scoring: ``blind_time`` (a sweep at which it lies inside the
    LiDAR blind spot; None if never) and ``event_time`` (a sweep at which it is in view)."""

    instance: int
    kind: str
    label: str
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    blind_time: float | None
    event_time: float

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def _sizes(kind: str, rng: np.random.Generator) -> tuple[float, float, float, float, Material]:
    """(height, depth along x, width along y, y centre, material) of a low obstacle."""
    u = rng.uniform
    r, g, b = (float(c) for c in u(0.4, 1.0, 3))
    tint = (r, g, b)
    if kind == "low_box":
        return u(0.10, 0.30), u(0.15, 0.30), u(0.25, 0.45), u(-0.3, 0.3), Material(u(0.35, 0.6), "plain", tint)
    if kind == "toy":
        return u(0.06, 0.15), u(0.08, 0.18), u(0.08, 0.18), u(-0.3, 0.3), Material(u(0.6, 0.9), "plain", tint)
    if kind == "cable":
        return u(0.03, 0.05), u(0.04, 0.08), u(1.2, 2.0), u(-0.2, 0.2), Material(u(0.15, 0.3), "plain")
    if kind == "kerb":
        return u(0.08, 0.15), u(0.12, 0.20), u(1.5, 2.5), u(-0.2, 0.2), Material(u(0.5, 0.65), "plain")
    if kind == "dark":
        dark = Material(0.04, "plain", (0.5, 0.5, 0.55), lidar_return=0.05)
        return u(0.25, 0.45), u(0.30, 0.50), u(0.40, 0.70), u(-0.3, 0.3), dark
    raise ValueError(f"unknown hazard kind {kind!r}")


def blind_sweep_time(x_near: float, x_far: float, height: float, speed: float, h_l: float) -> float | None:
    """The first sweep time at which an object of ``height`` spanning ``[x_near, x_far]`` on the path
    lies wholly below the lowest beam (with a 20 % margin for vibration), while its near edge is still
    ahead of the LiDAR; None if it never does."""
    if height >= h_l:
        return None
    reach = 0.8 * (h_l - height) / math.tan(math.radians(LOWEST_BEAM_DEG))
    k = math.ceil((x_far - reach) / speed * LIDAR_HZ)
    t = max(k, 0) / LIDAR_HZ
    return t if x_near - speed * t > 0.3 else None


def _slots(rng: np.random.Generator, n: int, lo: float = 3.5, hi: float = 13.0) -> list[float]:
    """``n`` x positions on the path, one per equal segment of [lo, hi] (shuffled between hazards)."""
    edges = np.linspace(lo, hi, n + 1)
    xs = [float(rng.uniform(a + 0.3, b - 0.6)) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    return [xs[i] for i in rng.permutation(n)]


def _box_hazard(i, kind, x, rng, speed, h_l):
    h, depth, width, yc, mat = _sizes(kind, rng)
    lo, hi = (x, yc - width / 2, 0.0), (x + depth, yc + width / 2, h)
    box = Box(tuple(map(float, lo)), tuple(map(float, hi)), "hazard", mat, instance=i)
    blind = blind_sweep_time(x, x + depth, h, speed, h_l)
    event = round(max(x - 3.5, 0.0) / speed * LIDAR_HZ) / LIDAR_HZ if kind == "dark" else blind
    return box, Hazard(i, kind, "hazard", box.lo, box.hi, blind, event if event is not None else 0.0)


def _rolling_ball(i, x_b, rng, speed):
    """A ball rolling across the path (from y = +2.4 m to -2.4 m) at ``x_b``, crossing y = 0 when the
    LiDAR is 0.9-1.3 m behind it (inside the blind spot)."""
    r, v = float(rng.uniform(0.07, 0.12)), float(rng.uniform(0.45, 0.7))
    lead = float(rng.uniform(0.9, 1.3))
    t_cross = max(x_b - lead, 0.5) / speed
    half = 2.4 / v
    ball = Sphere((x_b, 0.0, r), r, "ball", Material(0.9, "plain", (1.0, 0.4, 0.2)), (0.0, -v, 0.0), t_cross,
                  (t_cross - half, t_cross + half), instance=i)  # fmt: skip
    t_blind = round(t_cross * LIDAR_HZ) / LIDAR_HZ
    y = -v * (t_blind - t_cross)
    haz = Hazard(i, "ball", "ball", (x_b - r, y - r, 0.0), (x_b + r, y + r, 2 * r), t_blind, t_blind)
    return ball, haz


def add_hazards(scenario, seed: int, h_l: float = 0.61):
    """A copy of ``scenario`` with its hazards placed by ``seed`` (``scenario.hazards`` lists them)."""
    rng = np.random.default_rng(1_000 + 97 * int(seed) + scenario.id)
    scene = scenario.scene
    kinds = [*LOW_KINDS[scenario.id], "dark"]
    boxes, spheres, hazards = list(scene.boxes), list(scene.spheres), []
    next_id = 1
    slots = _slots(rng, len(kinds) + (scenario.id == 6))
    if scenario.id == 6:  # the rolling ball replaces the thrown one
        ball, haz = _rolling_ball(next_id, slots.pop(), rng, scenario.speed)
        spheres = [s for s in spheres if s.label != "ball"] + [ball]
        hazards.append(haz)
        next_id += 1
    for kind, x in zip(kinds, slots, strict=True):
        box, haz = _box_hazard(next_id, kind, x, rng, scenario.speed, h_l)
        boxes.append(box)
        hazards.append(haz)
        next_id += 1
    hand = [b for b in boxes if b.label == "hand"]
    if hand:  # scenario 5's airborne hand: seen by the LiDAR only
        lo = tuple(min(b.lo[k] for b in hand) for k in range(3))
        hi = tuple(max(b.hi[k] for b in hand) for k in range(3))
        boxes = [replace(b, instance=next_id) if b.label == "hand" else b for b in boxes]
        t = round(max(lo[0] - 3.0, 0.0) / scenario.speed * LIDAR_HZ) / LIDAR_HZ
        hazards.append(Hazard(next_id, "hand", "hand", lo, hi, None, t))
    out = replace(scenario, scene=replace(scene, boxes=boxes, spheres=spheres), hazards=hazards)
    out.scene.validate()
    return out
