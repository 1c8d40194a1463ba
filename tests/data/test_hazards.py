"""Hazards of the built-in scenarios: placed by the seed, labelled where their geometry projects,
invisible to the LiDAR inside its blind spot, and present in the scored frames."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from fusionnet.data.sim.hazards import LOW_KINDS
from fusionnet.data.sim.scenarios import get_scenario
from fusionnet.data.sim.scene import LABELS
from fusionnet.data.sim.simulate import select_sweeps
from fusionnet.data.sim.simulator import Rig, Simulator
from fusionnet.geometry import EquirectangularCamera


def _sim(sc, w=256, h=128, **kw):
    return Simulator(sc, Rig(camera=EquirectangularCamera(w, h)), seed=0, **kw)


@pytest.mark.parametrize("seed", [0, 7])
def test_kinds_fixed_positions_from_the_seed(seed):
    for sid in range(1, 7):
        sc = get_scenario(sid, seed=seed)
        kinds = [h.kind for h in sc.hazards]
        assert kinds.count("dark") == 1 and set(LOW_KINDS[sid]) <= set(kinds)
        assert ("ball" in kinds) == (sid == 6) and ("hand" in kinds) == (sid == 5)
        assert [h.instance for h in sc.hazards] == list(range(1, len(sc.hazards) + 1))
        for h in sc.hazards:
            if h.kind in LOW_KINDS[sid]:
                assert 0.03 <= h.hi[2] <= 0.30 and abs((h.lo[1] + h.hi[1]) / 2) < 0.6  # low, on the path
                assert h.blind_time is not None
    a, b = get_scenario(4, seed=seed), get_scenario(4, seed=seed + 1)
    assert [h.kind for h in a.hazards] == [h.kind for h in b.hazards]
    assert [h.lo for h in a.hazards] != [h.lo for h in b.hazards]
    assert get_scenario(4, seed=seed).hazards == a.hazards  # reproducible
    assert get_scenario(4).hazards == []  # the seed-free base scene


def _world_to_pixels(sim, t, pts_world):
    R, o = sim.trajectory.pose(torch.tensor(t, dtype=torch.float64))
    p_lidar = (pts_world - o) @ R  # R^T (p - o)
    uv, _, ok = sim.rig.camera.project(sim.rig.extrinsics.apply(p_lidar))
    return uv, ok


def _box_surface(lo, hi, n=60000, seed=0):
    g = np.random.default_rng(seed)
    p = g.uniform(lo, hi, (n, 3))
    axis = g.integers(0, 3, n)
    side = g.integers(0, 2, n)
    p[np.arange(n), axis] = np.where(side == 1, np.asarray(hi)[axis], np.asarray(lo)[axis])
    return torch.from_numpy(p)


@pytest.mark.parametrize("sid", [1, 4, 6])
def test_hazard_pixels_are_where_its_geometry_projects(sid):
    sc = get_scenario(sid, seed=0)
    sim = _sim(sc)
    for h in sc.hazards:
        t = h.blind_time if h.blind_time is not None else h.event_time
        cam = sim.render_camera(t)
        mine = cam.instance == h.instance
        assert mine.sum() >= 5, (h.kind, int(mine.sum()))
        assert not (cam.free & mine).any()  # hazards are never free
        assert (cam.label[mine] == LABELS[h.label]).all()
        uv, ok = _world_to_pixels(sim, cam.time, _box_surface(h.lo, h.hi) if h.kind != "ball" else _ball(h))
        u = uv[ok, 0].floor().long().clamp(0, cam.instance.shape[1] - 1)
        v = uv[ok, 1].floor().long().clamp(0, cam.instance.shape[0] - 1)
        hit = mine[v, u].float().mean()
        assert hit > 0.75, (h.kind, float(hit))  # the surface projects onto the labelled pixels
        covered = torch.zeros_like(mine)
        covered[v, u] = True
        grown = torch.nn.functional.max_pool2d(covered[None, None].float(), 5, 1, 2)[0, 0] > 0
        assert (mine & ~grown).sum() <= 0.05 * mine.sum()  # and the labelled pixels are where it projects


def _ball(h):
    c = torch.tensor([(h.lo[k] + h.hi[k]) / 2 for k in range(3)], dtype=torch.float64)
    r = (h.hi[0] - h.lo[0]) / 2
    d = torch.nn.functional.normalize(torch.randn(60000, 3, generator=torch.Generator().manual_seed(0)), dim=1)
    return c + r * d.double()


@pytest.mark.parametrize("sid", range(1, 7))
def test_no_lidar_return_inside_the_blind_spot(sid):
    sc = get_scenario(sid, seed=3)
    sim = _sim(sc, dropout=0.0)
    for h in sc.hazards:
        if h.blind_time is None:
            continue
        sweep = sim.scan_lidar(h.blind_time)
        assert not (sweep.instance == h.instance).any(), (h.kind, h.blind_time)
        if h.kind in ("low_box", "kerb"):  # seen from afar (before it slips under the beams)
            far = sim.scan_lidar(max(h.blind_time - 1.6, 0.0))
            assert (far.instance == h.instance).sum() >= 3, h.kind


def test_dark_obstacle_returns_mostly_drop_out():
    sc = get_scenario(2, seed=0)
    dark = next(h for h in sc.hazards if h.kind == "dark")
    bright_boxes = [
        replace(b, material=replace(b.material, lidar_return=1.0)) if b.instance == dark.instance else b
        for b in sc.scene.boxes
    ]
    bright = replace(sc, scene=replace(sc.scene, boxes=bright_boxes))
    t = dark.event_time
    n_dark = int((_sim(sc, dropout=0.0).scan_lidar(t).instance == dark.instance).sum())
    n_bright = int((_sim(bright, dropout=0.0).scan_lidar(t).instance == dark.instance).sum())
    assert n_bright >= 40 and n_dark <= 0.15 * n_bright, (n_dark, n_bright)


def test_scored_frames_include_every_hazard_and_the_ball_rolls_in_view():
    for sid in range(1, 7):
        sc = get_scenario(sid, seed=0)
        sim = _sim(sc)
        events = [h.blind_time if h.blind_time is not None else h.event_time for h in sc.hazards]
        for frames in (3, 12):
            times = select_sweeps(sim.lidar_times(), frames, events)
            for e in events:
                assert np.min(np.abs(times - e)) < 1e-9
    sc = get_scenario(6, seed=0)
    sim = _sim(sc, 128, 64)
    ball = next(h for h in sc.hazards if h.kind == "ball")
    even = select_sweeps(sim.lidar_times(), 12)
    seen = [(sim.render_camera(sim.paired_camera_time(float(t))).instance == ball.instance).any() for t in even]
    assert sum(seen) >= 3, sum(seen)  # a quarter of 12 evenly spaced frames
