"""Render the built-in scenarios: equirectangular camera frames and VLP-16 sweeps with ground truth.

Sensors follow SPEC §1-2: the LiDAR at ``H_L`` above the floor, the camera displaced by
``(dx, dy, H_C - H_L)`` with parallel axes, both rigidly mounted on a platform that drives along
+x and vibrates (small roll/pitch and bounce, larger outdoors). The LiDAR fires column by column
over 0.2 s while the platform moves (each return stores its firing time); its sweep timestamp is
the moment it fires straight ahead. Everything is vectorised torch and seeded: the same seed gives
bit-identical arrays on CPU.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from fusionnet.data.frame import rgb_to_grey
from fusionnet.data.sim.scenarios import Scenario
from fusionnet.data.sim.scene import LABELS, TEXTURES, Scene, cast_rays, primitive_instances, primitive_tables
from fusionnet.data.sim.textures import hash01, texture_value
from fusionnet.geometry.equirectangular import EquirectangularCamera
from fusionnet.geometry.extrinsics import PAPER_RIG, Extrinsics, rotation_from_rpy
from fusionnet.geometry.lidar import VLP16, LidarModel, polar_to_cartesian

CAMERA_FPS = 29.0
LIDAR_HZ = 5.0
TEXTURES_INDEX = {t: i for i, t in enumerate(TEXTURES)}


@dataclass
class Rig:
    """The sensor platform (defaults: the paper's, SPEC §1)."""

    h_c: float = PAPER_RIG["h_c"]
    h_l: float = PAPER_RIG["h_l"]
    dx: float = PAPER_RIG["dx"]
    dy: float = PAPER_RIG["dy"]
    lidar: LidarModel = VLP16
    camera: EquirectangularCamera = field(default_factory=lambda: EquirectangularCamera(1024, 512))

    @property
    def extrinsics(self) -> Extrinsics:
        return Extrinsics.paper(self.h_c, self.h_l, self.dx, self.dy)


class Trajectory:
    """Platform pose over time: straight drive at ``speed`` until ``stop_x``, plus seeded vibration.

    ``pose(t)`` gives the LiDAR frame in the world: rotation (3, 3) and origin (3,).
    """

    def __init__(self, scenario: Scenario, rig: Rig, seed: int = 0):
        self.speed, self.stop_x = scenario.speed, scenario.stop_x
        self.h_l = rig.h_l
        g = torch.Generator().manual_seed(10_000 + seed)
        self.freq = torch.tensor([2.3, 3.7, 6.1]) * (1 + 0.2 * torch.rand(3, generator=g))
        self.phase = torch.rand(3, 3, generator=g) * 2 * math.pi  # (component, harmonic)
        self.amp_rad = math.radians(scenario.vibration_deg)
        self.amp_z = scenario.vibration_z

    def x(self, t: torch.Tensor) -> torch.Tensor:
        return torch.clamp(self.speed * t, max=self.stop_x)

    def vibration(self, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """roll, pitch (radians) and bounce (m) at times ``t``; zero once the platform has stopped."""
        t = t.double()
        moving = (self.speed * t < self.stop_x).double()
        w = [torch.sin(2 * math.pi * self.freq[k] * t[..., None] + self.phase[k]).mean(-1) for k in range(3)]
        return w[0] * self.amp_rad * moving, w[1] * self.amp_rad * moving, w[2] * self.amp_z * moving

    def pose(self, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """World-from-LiDAR rotation (..., 3, 3) and LiDAR origin (..., 3) at times ``t`` (float64)."""
        t = torch.as_tensor(t, dtype=torch.float64)
        roll, pitch, bounce = self.vibration(t)
        R = rotation_from_rpy(roll, pitch, torch.zeros_like(roll))
        origin = torch.stack((self.x(t), torch.zeros_like(t), self.h_l + bounce), -1)
        return R, origin

    def pose_matrix(self, t: float) -> np.ndarray:
        """4x4 world-from-LiDAR transform at time ``t``."""
        R, o = self.pose(torch.tensor(t, dtype=torch.float64))
        m = np.eye(4)
        m[:3, :3] = R.numpy()
        m[:3, 3] = o.numpy()
        return m


def shadow_casters(scene: Scene) -> Scene:
    """The scene without walls and ceiling (indoor lights are under the ceiling)."""
    return replace(scene, boxes=[b for b in scene.boxes if b.label not in ("wall", "window")])


def shadow_footprints(scene: Scene, ldir: torch.Tensor, time: float) -> torch.Tensor | None:
    """Floor rectangles ``(xmin, ymin, xmax, ymax)`` (P, 4) that contain each caster's shadow, or None.

    A caster's bounding box is projected onto the floor along the light direction ``ldir``
    (pointing down, away from the light); the rectangle spans the box's own footprint too.
    """
    boxes = [(b.lo, b.hi) for b in scene.boxes]
    boxes += [
        (
            (c.centre[0] - c.radius, c.centre[1] - c.radius, c.z[0]),
            (c.centre[0] + c.radius, c.centre[1] + c.radius, c.z[1]),
        )
        for c in scene.cylinders
    ]
    for sp in scene.spheres:
        if sp.active[0] <= time <= sp.active[1]:
            c = [a + v * (time - sp.t0) for a, v in zip(sp.centre, sp.velocity, strict=True)]
            boxes.append(
                (
                    (c[0] - sp.radius, c[1] - sp.radius, c[2] - sp.radius),
                    (c[0] + sp.radius, c[1] + sp.radius, c[2] + sp.radius),
                )
            )
    if not boxes or float(ldir[2]) >= 0:
        return None
    lo = torch.tensor([b[0] for b in boxes], dtype=ldir.dtype)
    hi = torch.tensor([b[1] for b in boxes], dtype=ldir.dtype)
    shift = hi[:, 2:3] / -ldir[2] * ldir[:2]  # where the top of the box lands on the floor, relative
    xy_lo = torch.minimum(lo[:, :2], lo[:, :2] + shift)
    xy_hi = torch.maximum(hi[:, :2], hi[:, :2] + shift)
    return torch.cat((xy_lo, xy_hi), 1) + torch.tensor([-0.01, -0.01, 0.01, 0.01], dtype=ldir.dtype)


def _shade(scenario: Scenario, hits, dirs, time: float, seed: int, shadows: bool = True):
    """Grey level in [0, 1] (before saturation and noise) and RGB tint for each hit."""
    scene = scenario.scene
    labels, albedo, tex, tint, emis = primitive_tables(scene, dirs.device)
    hit = hits.prim >= 0
    prim = hits.prim.clamp_min(0)
    a = albedo[prim].clone()
    k = tex[prim].clone()
    tn = tint[prim].clone()
    floor = hit & (prim == 0)
    for x0, mat in scene.floor_zones:  # surface changes along the drive
        zone = floor & (hits.point[:, 0] >= x0)
        a = torch.where(zone, torch.tensor(mat.albedo), a)
        k = torch.where(zone, torch.tensor(TEXTURES_INDEX[mat.texture]), k)
        tn = torch.where(zone[:, None], torch.tensor(mat.tint), tn)
    base = a * texture_value(k, hits.point, seed)
    light = scene.light
    ldir = torch.tensor(light.direction, dtype=dirs.dtype, device=dirs.device)
    ldir = ldir / ldir.norm()
    lam = (hits.normal.to(dirs.dtype) @ -ldir).clamp_min(0)
    vis = torch.ones_like(lam)
    if shadows:
        # the light is inside the room: walls and ceiling cast no shadow, objects do. Each caster is
        # tested only against the lit points inside its shadow footprint (plus every lit point off
        # the floor, whose footprint test does not apply): one loop over the ~10 casters
        casters = shadow_casters(scene)
        fp = shadow_footprints(casters, ldir, time)
        lit = hit & (lam > 0)
        if fp is not None:
            p = hits.point
            off_floor = ~(floor & (p[:, 2].abs() < 1e-3))
            singles = [replace(casters, boxes=[b], cylinders=[], spheres=[]) for b in casters.boxes]
            singles += [replace(casters, boxes=[], cylinders=[c], spheres=[]) for c in casters.cylinders]
            singles += [
                replace(casters, boxes=[], cylinders=[], spheres=[sp])
                for sp in casters.spheres
                if sp.active[0] <= time <= sp.active[1]
            ]
            for k, single in enumerate(singles):
                inside = (p[:, 0] >= fp[k, 0]) & (p[:, 0] <= fp[k, 2]) & (p[:, 1] >= fp[k, 1]) & (p[:, 1] <= fp[k, 3])
                idx = torch.nonzero(lit & (inside | off_floor) & (vis > 0)).squeeze(1)
                if idx.numel() == 0:
                    continue
                o = p[idx] + hits.normal[idx] * 1e-3
                sh = cast_rays(single, o, (-ldir).expand(idx.numel(), 3).contiguous(), time, eps=1e-4)
                vis[idx] = torch.where(torch.isinf(sh.t), vis[idx], torch.zeros_like(vis[idx]))
    grey = base * (light.ambient + light.intensity * lam * vis) + emis[prim]
    for gl in scene.glare:
        d2 = (hits.point[:, 0] - gl.centre[0]) ** 2 + (hits.point[:, 1] - gl.centre[1]) ** 2
        grey = grey + floor * gl.gain * torch.exp(-d2 / gl.radius**2) * vis
    sky = 0.85 if scene.outdoor else 0.05
    grey = torch.where(hit, grey, torch.full_like(grey, sky))
    tn = torch.where(hit[:, None], tn, torch.tensor([0.8, 0.9, 1.0]) if scene.outdoor else tn)
    return grey, tn, torch.where(hit, labels[prim], torch.zeros_like(prim))


@dataclass
class CameraFrame:
    """One rendered camera frame with ground truth (arrays (H, W))."""

    time: float
    grey: torch.Tensor
    rgb: np.ndarray
    range: torch.Tensor
    label: torch.Tensor
    free: torch.Tensor
    pose: np.ndarray
    instance: torch.Tensor | None = None
    """(H, W) hazard instance id per pixel (0 = none)."""


@dataclass
class LidarSweep:
    """One VLP-16 sweep: per-return arrays (N,) and its timestamp (the forward firing)."""

    time: float
    d: torch.Tensor
    beta: torch.Tensor
    gamma: torch.Tensor
    intensity: torch.Tensor
    ring: torch.Tensor
    t: torch.Tensor
    label: torch.Tensor
    pose: np.ndarray
    instance: torch.Tensor | None = None
    """(N,) hazard instance id of each return (0 = none)."""

    def points(self) -> torch.Tensor:
        """(N, 3) in the LiDAR frame at each return's firing time."""
        return polar_to_cartesian(self.d, self.beta, self.gamma)


class Simulator:
    """Renders a scenario with a rig.

    Args:
        scenario: a :class:`~fusionnet.data.sim.scenarios.Scenario`.
        rig: sensors and their placement.
        seed: varies textures, noise, dropouts and vibration.
        dropout: probability that a LiDAR return is lost.
        lost_beam: ring index of a laser that returns nothing (the paper's Fig. 9), or None.
        image_noise: std of additive grey noise.
        shadows: cast shadow rays (hard shadows).
    """

    def __init__(
        self,
        scenario: Scenario,
        rig: Rig | None = None,
        seed: int = 0,
        dropout: float = 0.01,
        lost_beam: int | None = None,
        image_noise: float = 0.01,
        shadows: bool = True,
    ):
        self.scenario = scenario
        self.rig = rig or Rig()
        self.seed = int(seed)
        self.dropout, self.lost_beam = float(dropout), lost_beam
        self.image_noise, self.shadows = float(image_noise), bool(shadows)
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must lie in [0, 1), got {dropout}")
        if lost_beam is not None and not 0 <= lost_beam < self.rig.lidar.n_beams:
            raise ValueError(f"lost_beam must be a ring index in [0, {self.rig.lidar.n_beams}), got {lost_beam}")
        self.trajectory = Trajectory(scenario, self.rig, seed)
        self._rays = self.rig.camera.rays(torch.float32).reshape(-1, 3)
        self._cam_offset = torch.tensor([self.rig.dx, self.rig.dy, self.rig.h_c - self.rig.h_l], dtype=torch.float64)

    def camera_times(self) -> np.ndarray:
        return np.arange(0.0, self.scenario.duration, 1.0 / CAMERA_FPS)

    def lidar_times(self) -> np.ndarray:
        return np.arange(0.0, self.scenario.duration, 1.0 / LIDAR_HZ)

    def paired_camera_time(self, t_lidar: float) -> float:
        """The camera frame nearest in time to a sweep."""
        ct = self.camera_times()
        return float(ct[np.argmin(np.abs(ct - t_lidar))])

    def render_camera(self, time: float) -> CameraFrame:
        cam = self.rig.camera
        R, o = self.trajectory.pose(torch.tensor(time, dtype=torch.float64))
        origin = (o + R @ self._cam_offset).float()
        dirs = self._rays @ R.float().T
        hits = cast_rays(self.scenario.scene, origin, dirs, time)
        grey, tint, label = _shade(self.scenario, hits, dirs, time, self.seed, self.shadows)
        H, W = cam.height, cam.width
        frame_idx = int(round(time * CAMERA_FPS))
        g = torch.Generator().manual_seed(self.seed * 1_000_003 + frame_idx)
        grey = grey + self.image_noise * torch.randn(grey.shape, generator=g)
        grey = grey.clamp(0, 1)  # saturation (glare, sky)
        rgb = (grey[:, None] * tint).clamp(0, 1)
        rgb8 = (rgb.reshape(H, W, 3) * 255 + 0.5).to(torch.uint8).numpy()
        rng = torch.where(torch.isinf(hits.t), torch.zeros_like(hits.t), hits.t).reshape(H, W)
        label = label.reshape(H, W).to(torch.uint8)
        inst_table, _ = primitive_instances(self.scenario.scene)
        inst = torch.where(hits.prim >= 0, inst_table[hits.prim.clamp_min(0)], 0).reshape(H, W).to(torch.uint8)
        free = label == LABELS["floor"]
        pose = self.trajectory.pose_matrix(time)
        return CameraFrame(time, rgb_to_grey(rgb8), rgb8, rng, label, free, pose, inst)

    def scan_lidar(self, time: float) -> LidarSweep:
        lid = self.rig.lidar
        beta, gamma = lid.scan_angles(torch.float64)  # (R, A), gamma from -180 upwards
        A = lid.n_azimuth
        period = 1.0 / LIDAR_HZ
        # the head turns clockwise (gamma decreasing); gamma = 0 is fired at `time`
        t_fire = time - gamma / (2 * math.pi) * period
        Rw, ow = self.trajectory.pose(t_fire)  # (R, A, 3, 3), (R, A, 3)
        d_body = polar_to_cartesian(torch.ones_like(beta), beta, gamma)
        dirs = (Rw @ d_body[..., None])[..., 0]
        ring = torch.arange(lid.n_beams)[:, None].expand(-1, A)
        # every ray starts from the platform pose at its own firing time (exact); only moving
        # objects are evaluated per group of 45 degrees of azimuth (25 ms), at the group's mean time
        d = torch.full(beta.shape, float("inf"), dtype=torch.float64)
        lab = torch.zeros(beta.shape, dtype=torch.long)
        prim = torch.full(beta.shape, -1, dtype=torch.long)
        labels, _, _, _, _ = primitive_tables(self.scenario.scene)
        inst_table, ret_table = primitive_instances(self.scenario.scene)
        groups = 8
        for k in range(groups):  # 8 time slices of the sweep, each fully vectorised
            sl = slice(k * A // groups, (k + 1) * A // groups)
            tk = float(t_fire[0, sl].mean())
            hits = cast_rays(
                self.scenario.scene, ow[:, sl].reshape(-1, 3).float(), dirs[:, sl].reshape(-1, 3).float(), tk
            )
            d[:, sl] = hits.t.double().reshape(lid.n_beams, -1)
            lab[:, sl] = torch.where(hits.prim >= 0, labels[hits.prim.clamp_min(0)], 0).reshape(lid.n_beams, -1)
            prim[:, sl] = hits.prim.reshape(lid.n_beams, -1)
        sweep_idx = int(round(time * LIDAR_HZ))
        g = torch.Generator().manual_seed(self.seed * 7_000_003 + sweep_idx)
        noise = torch.randn(d.shape, generator=g, dtype=torch.float64) * lid.range_noise
        keep = torch.isfinite(d) & (d >= lid.min_range) & (d <= lid.max_range)
        keep &= torch.rand(d.shape, generator=g, dtype=torch.float64) >= self.dropout
        if self.lost_beam is not None:
            keep &= ring != self.lost_beam
        absorbing = ret_table < 1.0
        if bool(absorbing.any()):  # dark surfaces: most returns drop out (own stream: other returns unchanged)
            g2 = torch.Generator().manual_seed(self.seed * 9_000_011 + sweep_idx)
            p_ret = ret_table.double()[prim.clamp_min(0)]
            keep &= torch.rand(d.shape, generator=g2, dtype=torch.float64) < p_ret
        dn = (d + noise)[keep]
        inten = (50 + 50 * hash01(ring[keep], lab[keep], self.seed)).float()
        return LidarSweep(
            time,
            dn.float(),
            beta[keep].float(),
            gamma[keep].float(),
            inten,
            ring[keep],
            t_fire[keep].float(),
            lab[keep].to(torch.uint8),
            self.trajectory.pose_matrix(time),
            torch.where(prim >= 0, inst_table[prim.clamp_min(0)], 0)[keep].to(torch.uint8),
        )

    def sweep_to_camera_time(self, sweep: LidarSweep, t_ref: float) -> torch.Tensor:
        """Motion-compensate a sweep: its returns in the LiDAR frame at time ``t_ref`` (N, 3)."""
        return compensate_motion(sweep.points().double(), sweep.t.double(), self.trajectory.pose, t_ref).float()


def compensate_motion(points: torch.Tensor, times: torch.Tensor, pose_fn, t_ref: float) -> torch.Tensor:
    """Move LiDAR points recorded at their firing ``times`` into the LiDAR frame at ``t_ref``.

    Args:
        points: (N, 3) each in the LiDAR frame at its own time.
        times: (N,) firing times.
        pose_fn: ``t -> (R (..., 3, 3), origin (..., 3))`` world-from-LiDAR.
        t_ref: reference time.
    """
    R, o = pose_fn(times.double())
    world = (R @ points.double()[..., None])[..., 0] + o
    Rr, orf = pose_fn(torch.tensor(t_ref, dtype=torch.float64))
    return (world - orf) @ Rr
