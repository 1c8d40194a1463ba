"""The LiDAR memory and beam coverage (SPEC §4 item 8) against plain references."""

import math

import numpy as np
import pytest
import torch

from fusionnet.ogm import GridSpec
from fusionnet.ogm.coverage import pass_height
from fusionnet.ogm.memory import LidarMemory, MemorySettings, sweep_log_odds, warp_grid


def naive_pass_height(points, h_l, spec, max_height):
    """Per ray, sample every 1 mm and keep the lowest height below max_height per cell."""
    n = spec.cells
    out = np.full((n, n), np.inf)
    for p in points.numpy().astype(np.float64):
        r = math.hypot(p[0], p[1])
        for t in np.arange(0.0, r + 1e-9, 0.001):
            z = h_l + (p[2] + h_l - h_l) * t / r
            if z >= max_height:
                continue
            x, y = p[0] * t / r, p[1] * t / r
            i, j = math.floor((x + spec.size / 2) / spec.resolution), math.floor((y + spec.size / 2) / spec.resolution)
            if 0 <= i < n and 0 <= j < n:
                out[i, j] = min(out[i, j], max(z, 0.0))
    return out


def test_pass_height_matches_a_fine_ray_march():
    g = torch.Generator().manual_seed(0)
    spec = GridSpec(0.2, 8.0)
    ang = torch.rand(40, generator=g) * 2 * math.pi
    rng = 1.0 + 2.5 * torch.rand(40, generator=g)
    z = -0.6 + 0.3 * torch.rand(40, generator=g)  # floor returns and low objects, LiDAR 0.6 m up
    pts = torch.stack((rng * torch.cos(ang), rng * torch.sin(ang), z), 1)
    got = pass_height(pts, 0.6, spec, max_height=0.2).numpy()
    ref = naive_pass_height(pts, 0.6, spec, 0.2)
    both = np.isfinite(got) & np.isfinite(ref)
    # half-cell samples against 1 mm ones: the same cells, heights within the drop over half a cell
    assert np.isfinite(got).sum() >= 0.8 * np.isfinite(ref).sum()
    assert not (np.isfinite(got) & ~np.isfinite(ref)).any()
    assert np.abs(got[both] - ref[both]).max() < 0.6 * 0.1 / 1.0 + 1e-6


def test_pass_height_bad_input_and_empty():
    spec = GridSpec()
    with pytest.raises(ValueError, match="shape"):
        pass_height(torch.zeros(5, 2), 0.6, spec)
    assert torch.isinf(pass_height(torch.zeros(0, 3), 0.6, spec)).all()
    nan = torch.tensor([[float("nan"), 0.0, -0.6], [float("inf"), 1.0, -0.6]])
    assert torch.isinf(pass_height(nan, 0.6, spec)).all()


def test_sweep_log_odds_occupied_free_and_unknown():
    spec = GridSpec(0.1, 10.0)
    pts = torch.tensor([[3.0, 0.0, -0.6], [0.0, 3.05, -0.3]])  # a floor return ahead, a box return left
    lo = sweep_log_odds(pts, 0.6, spec)
    i, j, _ = spec.cell_of(torch.tensor([[3.0, 0.0], [0.0, 3.05], [1.0, 0.0]]))
    assert lo[i[0], j[0]] == pytest.approx(-1.0)  # the floor return's own cell: a grazing beam
    assert lo[i[1], j[1]] == pytest.approx(2.0)  # occupied
    assert lo[i[2], j[2]] == 0.0  # the beam passed 0.4 m up there: nothing known


def test_warp_grid_follows_the_robot():
    spec = GridSpec(0.1, 10.0)
    grid = torch.zeros(spec.cells, spec.cells)
    i, j, _ = spec.cell_of(torch.tensor([[3.05, 0.05]]))
    grid[i, j] = 2.0
    moved = np.eye(4)
    moved[0, 3] = 1.0  # the robot drove 1 m forward: past_from_now shifts x by +1
    out = warp_grid(grid, spec, moved, 0.6)
    i2, j2, _ = spec.cell_of(torch.tensor([[2.05, 0.05]]))
    assert out[i2, j2] == 2.0 and float(out.sum()) == 2.0


def _pose(x):
    m = np.eye(4)
    m[0, 3] = x
    return m


def test_memory_keeps_a_static_box_and_forgets_with_age():
    spec = GridSpec(0.1, 10.0)
    mem = LidarMemory(spec, 0.6, MemorySettings(window=3.0, decay=1.0))
    box = torch.tensor([[3.05, 0.05, -0.4]])  # in the robot frame at x = 0: world x = 3.05
    mem.add(box, _pose(0.0), 0.0)
    mem.add(torch.zeros(0, 3), _pose(1.4), 1.0)
    g = mem.query(_pose(1.4), 1.0)
    i, j, _ = spec.cell_of(torch.tensor([[1.65, 0.05]]))  # the same world cell, 1.4 m nearer
    assert float(g.log_odds[i, j]) == pytest.approx(2.0 * math.exp(-1.0), rel=1e-5)
    assert float(g.age[i, j]) == pytest.approx(1.0)
    mem.add(torch.zeros(0, 3), _pose(2.8), 4.5)  # past the window: forgotten
    assert float(mem.query(_pose(2.8), 4.5).log_odds.abs().max()) == 0.0


def test_memory_is_causal_and_checks_input():
    spec = GridSpec(0.1, 10.0)
    mem = LidarMemory(spec, 0.6)
    mem.add(torch.tensor([[3.0, 0.0, -0.3]]), _pose(0.0), 1.0)
    assert float(mem.query(_pose(0.0), 0.5).log_odds.abs().max()) == 0.0  # a later sweep is not seen
    with pytest.raises(ValueError, match="older"):
        mem.add(torch.zeros(0, 3), _pose(0.0), 0.5)
    with pytest.raises(ValueError, match="4x4"):
        mem.add(torch.zeros(0, 3), np.eye(3), 2.0)
    with pytest.raises(ValueError, match="memory.decay must be"):
        LidarMemory(spec, 0.6, {"decay": float("nan")})
    with pytest.raises(ValueError, match="memory.tau is memory.decay now"):
        LidarMemory(spec, 0.6, {"tau": 1.0})
    with pytest.raises(ValueError, match=r"unknown memory setting\(s\) \['windw'\]; known: \['window'"):
        LidarMemory(spec, 0.6, {"windw": 2.0})
    for name, bad in (("window", 0), ("clamp", True), ("l_occ", -1.0), ("l_free", 1.0), ("l_raised", -0.5)):
        with pytest.raises(ValueError, match=name):
            MemorySettings(**{name: bad})
    settings = MemorySettings.of({"window": 2.0})
    assert settings == MemorySettings(window=2.0) and hash(settings) == hash(MemorySettings(window=2.0))
    assert LidarMemory(spec, 0.6, settings).window == 2.0


def _tilted_sweep(seed=0, sigma=0.008, pitch_deg=0.6, cable_height=0.04):
    """Floor returns on rings 2-5.5 m out, tilted by the platform's pitch, with Gaussian height noise,
    and a cable strip 3.0-3.06 m ahead (0.04 m high) across the path; LiDAR 0.6 m up."""
    g = np.random.default_rng(seed)
    r = np.repeat(np.linspace(2.0, 5.5, 15), 1800)
    az = np.tile(np.linspace(-np.pi, np.pi, 1800, endpoint=False), 15)
    x, y = r * np.cos(az), r * np.sin(az)
    z = -0.6 + x * math.tan(math.radians(pitch_deg)) + g.normal(0, sigma, x.size)
    on = (x > 3.0) & (x < 3.06) & (np.abs(y) < 0.8)
    z[on] += cable_height
    cx = np.repeat(np.linspace(3.005, 3.055, 6), 120)  # returns on the cable's top
    cy = np.tile(np.linspace(-0.75, 0.75, 120), 6)
    cz = -0.6 + cx * math.tan(math.radians(pitch_deg)) + cable_height + g.normal(0, sigma, cx.size)
    pts = np.concatenate((np.stack((x, y, z), 1), np.stack((cx, cy, cz), 1)))
    return torch.tensor(pts, dtype=torch.float32)


def test_raised_cells_find_a_cable_under_the_obstacle_height_and_no_floor():
    from fusionnet.ogm.memory import floor_plane, raised_cells

    spec = GridSpec(0.1, 12.0)
    pts = _tilted_sweep()
    # reference: the true plane (pitch known) and the true noise, 3 sigma, two returns a cell
    x = pts[:, 0].double().numpy()
    true_h = pts[:, 2].double().numpy() + 0.6 - x * math.tan(math.radians(0.6))
    got_h = floor_plane(pts, 0.6, 0.10).double().numpy()
    floor = true_h < 0.02
    assert np.abs(got_h[floor] - true_h[floor]).max() < 0.004  # the fitted plane follows the tilt
    i, j, _ = spec.cell_of(pts[:, :2])
    ref = np.zeros(spec.cells**2, int)
    np.add.at(ref, (i * spec.cells + j).numpy()[true_h > 3 * 0.008], 1)
    ref_raised = ref >= 2
    got = raised_cells(pts, 0.6, spec, 0.10, 3.0).numpy()
    cable = np.zeros(spec.cells**2, bool)
    cable[(i * spec.cells + j).numpy()[(x > 3.0) & (x < 3.06) & (np.abs(pts[:, 1].numpy()) < 0.75)]] = True
    assert got[cable].mean() > 0.9 and ref_raised[cable].mean() > 0.9
    assert (got & ~cable).sum() <= 3  # a floor cell raised by noise is rare (the reference: the same)
    assert abs(int((got & ~cable).sum()) - int((ref_raised & ~cable).sum())) <= 3
    lo = sweep_log_odds(pts, 0.6, spec, l_raised=2.0)
    assert (lo.reshape(-1)[torch.from_numpy(cable)] == 2.0).float().mean() > 0.9
    assert (sweep_log_odds(pts, 0.6, spec, l_raised=0.0).reshape(-1)[torch.from_numpy(cable)] < 0).all()  # off


def test_raised_cells_need_a_floor_to_measure_noise():
    from fusionnet.ogm.memory import raised_cells

    spec = GridSpec(0.1, 10.0)
    pts = torch.tensor([[3.0, 0.0, -0.55], [3.01, 0.0, -0.55], [3.02, 0.0, -0.55]])
    assert not raised_cells(pts, 0.6, spec, 0.10, 3.0).any()
    with pytest.raises(ValueError, match="raised_sigma"):
        LidarMemory(spec, 0.6, {"raised_sigma": float("nan")})


def test_evidence_memory_is_the_decayed_mean_of_each_cells_values():
    from fusionnet.ogm.memory import EvidenceMemory

    spec = GridSpec(0.5, 10.0)
    n = spec.cells
    mem = EvidenceMemory(spec, 0.6, window=3.0, decay=1.0)
    # the same floor spot seen from three poses (the robot drives 0.5 m between frames)
    values = [(0.0, 2.0, 4), (1.0, -1.0, 2), (2.0, 0.5, 1)]
    for t, v, c in values:
        total, count = torch.zeros(n * n), torch.zeros(n * n)
        pos = torch.tensor([[3.1 - 0.5 * t, 0.1]])  # the spot in that frame's LiDAR frame
        ii, jj, _ = spec.cell_of(pos)
        total[ii * n + jj], count[ii * n + jj] = v * c, c
        mem.add(total, count, _pose(0.5 * t), t)
    mean, weight = mem.query(_pose(1.0), 2.0)
    k = [math.exp(-(2.0 - t)) * c for t, _, c in values]
    ref = sum(kk * v for kk, (_, v, _) in zip(k, values, strict=True)) / sum(k)
    ii, jj, _ = spec.cell_of(torch.tensor([[3.1 - 1.0, 0.1]]))
    assert float(mean[ii, jj]) == pytest.approx(ref, rel=1e-5)
    assert float(weight[ii, jj]) == pytest.approx(sum(k), rel=1e-5)
    assert float(weight.sum()) == pytest.approx(sum(k), rel=1e-5)  # nothing anywhere else
    with pytest.raises(ValueError, match="older"):
        mem.add(torch.zeros(n * n), torch.zeros(n * n), _pose(0.0), 1.0)
    with pytest.raises(ValueError, match="decay"):
        EvidenceMemory(spec, 0.6, decay=0)
