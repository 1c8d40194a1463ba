import math

import numpy as np
import pytest
import torch

from fusionnet.geometry import VLP16, EquirectangularCamera, Extrinsics
from fusionnet.ogm import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    GridSpec,
    accumulate_sweeps,
    conservative_fusion,
    grid_to_mask,
    image_grid,
    lidar_grid,
    spread,
    uncertainty_fusion,
)

H_L = 0.61
SPEC = GridSpec()


def cell(g, x, y):
    i, j, _ = SPEC.cell_of(torch.tensor([x, y]))
    return int(g[i, j])


def _wall(x=5.0):
    ys = torch.linspace(-3, 3, 300)
    zs = torch.linspace(-0.5, 0.3, 5)
    return torch.stack(torch.meshgrid(torch.tensor([x]), ys, zs, indexing="ij"), -1).reshape(-1, 3)


def test_wall_at_5m_free_before_unknown_behind():
    g = lidar_grid(_wall(5.0), H_L)
    assert g.shape == (200, 200) and g.dtype == torch.int8
    for x in (0.5, 2.0, 4.8):
        assert cell(g, x, 0.0) == FREE
    assert cell(g, 5.02, 0.0) == OCCUPIED
    for x in (5.5, 7.0, 9.9):
        assert cell(g, x, 0.0) == UNKNOWN
    assert cell(g, -3.0, 0.0) == UNKNOWN  # nothing seen behind the robot


def test_floor_returns_free_airborne_flattened_nan_ignored():
    floor = torch.tensor([[3.0, 0.0, -H_L], [3.0, 1.0, -H_L + 0.02]])
    hand = torch.tensor([[2.0, -1.0, 0.8 - H_L]])  # 0.8 m up: occupies its floor cell
    pts = torch.cat((floor, hand, torch.tensor([[math.nan, 0.0, 0.0], [math.inf, 1.0, 1.0]])))
    g = lidar_grid(pts, H_L)
    assert cell(g, 3.0, 0.0) == FREE and cell(g, 1.5, 0.0) == FREE and cell(g, 3.0, 1.0) == FREE
    assert cell(g, 2.0, -1.0) == OCCUPIED
    empty = lidar_grid(torch.zeros(0, 3), H_L)
    assert (empty == UNKNOWN).all()


def test_image_grid_and_mask_round_trip():
    cam = EquirectangularCamera(256, 128)
    ext = Extrinsics.paper()
    not_free = torch.zeros(128, 256, dtype=torch.bool)
    ig = image_grid(not_free, cam, ext, H_L)
    # everything on the floor in view within the grid is free; behind the 240-degree view unknown
    assert cell(ig, 3.0, 0.0) == FREE and cell(ig, -8.0, 0.0) == UNKNOWN
    mask = grid_to_mask(ig, cam, ext, H_L)
    rays = cam.rays()
    assert not mask[rays[..., 2] > 0].any()  # nothing above the horizon is floor
    assert mask[100].float().mean() > 0.9  # floor 0.5 m from the camera, all around its 240-degree view
    # an obstacle region in the image lands in front of the robot
    nf = not_free.clone()
    nf[100:, 118:138] = True  # below the horizon, straight ahead
    ig2 = image_grid(nf, cam, ext, H_L)
    assert cell(ig2, 0.8, 0.07) == OCCUPIED


def _blind_case():
    """LiDAR: free everywhere in front (its rays pass over the blind spot), a wall at 6 m, and an
    airborne return (a hand) at 3 m. Image: an obstacle at 1.2 m the LiDAR cannot see."""
    pts = torch.cat((_wall(6.0), torch.tensor([[3.0, 0.5, 0.8 - H_L]])))
    lg = lidar_grid(pts, H_L)
    ig = torch.full_like(lg, FREE)
    i, j, _ = SPEC.cell_of(torch.tensor([1.2, 0.0]))
    ig[i - 1 : i + 2, j - 1 : j + 2] = OCCUPIED
    return lg, ig


def test_blind_spot_obstacle_survives_uncertainty_fusion():
    lg, ig = _blind_case()
    assert cell(lg, 1.2, 0.0) == FREE  # the LiDAR is blind there
    res = uncertainty_fusion(lg, ig, VLP16.blind_spot_range())
    assert cell(res.state, 1.2, 0.0) == OCCUPIED
    # its confidences say why: the LiDAR's "free" counts for nothing in the blind spot
    i, j, _ = SPEC.cell_of(torch.tensor([1.2, 0.0]))
    assert res.lidar_confidence[i, j] == 0 and res.image_confidence[i, j] == 1
    # the airborne return the image does not see stays an obstacle and blocks nothing else
    assert cell(res.state, 3.0, 0.5) == OCCUPIED
    assert cell(res.state, 4.0, 0.0) == FREE and cell(res.state, 2.0, 0.0) == FREE
    # beyond the blind spot the LiDAR's free evidence outweighs a (false) image obstacle
    ig2 = ig.clone()
    i, j, _ = SPEC.cell_of(torch.tensor([4.0, -1.0]))
    ig2[i, j] = OCCUPIED
    assert cell(uncertainty_fusion(lg, ig2, VLP16.blind_spot_range()).state, 4.0, -1.0) == FREE


def test_conservative_fusion_nearest_obstacle_wins():
    lg, ig = _blind_case()
    cons = conservative_fusion(lg, ig)
    assert cell(cons, 1.2, 0.0) == OCCUPIED
    assert cell(cons, 2.0, 0.0) == UNKNOWN  # hidden behind the near obstacle
    assert cell(cons, 4.0, -2.5) == FREE  # other rays unaffected


def test_accumulation_spread_with_and_without_compensation():
    # a static wall at x = 10 m seen from a robot moving at 1.4 m/s, 5 sweeps over 1 s
    pts, poses = [], []
    for k in range(5):
        x_robot = 1.4 * 0.2 * k
        T = np.eye(4)
        T[0, 3] = x_robot
        poses.append(T)
        pts.append(torch.tensor([[10.0 - x_robot, y, 0.0] for y in np.linspace(-1, 1, 21)]))
    raw = accumulate_sweeps(pts, poses, 4, compensate=False)
    comp = accumulate_sweeps(pts, poses, 4, compensate=True)
    assert spread(comp[:, 0]) < 1e-6
    assert abs(spread(raw[:, 0], 0.0, 1.0) - 1.4 * 0.8) < 1e-5


def _visibility_reference(state, spec, origin):
    """Per-cell loop in numpy: a free cell is hidden when a half-cell-step sample strictly before it
    on the segment from ``origin`` lies in an occupied cell."""
    n, res = spec.cells, spec.resolution
    st = state.numpy()
    out = st.copy()
    for i in range(n):
        for j in range(n):
            if st[i, j] != FREE:
                continue
            c = np.array([(i + 0.5) * res - spec.size / 2, (j + 0.5) * res - spec.size / 2])
            d = c - np.array(origin)
            dist = np.linalg.norm(d)
            for t in np.arange(0.0, dist - 0.75 * res, res / 2):
                p = np.array(origin) + d / max(dist, 1e-9) * t
                a, b = np.floor((p + spec.size / 2) / res).astype(int)
                if 0 <= a < n and 0 <= b < n and st[a, b] == OCCUPIED:
                    out[i, j] = UNKNOWN
                    break
    return out


@pytest.mark.parametrize("keep_table", [True, False, "chunks"])
def test_visibility_cut_matches_a_per_cell_reference_for_any_origin(keep_table, monkeypatch):
    import functools

    from fusionnet.ogm import grid
    from fusionnet.ogm.grid import visibility_cut

    monkeypatch.setattr(grid, "_SIGHT_LINES", {})
    if not keep_table:  # a grid too fine for the kept table computes the same lines per call
        monkeypatch.setattr(grid, "SIGHT_LINE_BYTES", 0)
    if keep_table == "chunks":  # the length-sorted table gathered in many chunks of their own widths
        monkeypatch.setattr(grid, "_sight_lines", functools.partial(grid._sight_lines, chunk=37))

    spec = GridSpec(0.5, 10.0)
    g = torch.Generator().manual_seed(0)
    r = torch.rand(spec.cells, spec.cells, generator=g)
    state = torch.where(r < 0.05, OCCUPIED, torch.where(r < 0.8, FREE, UNKNOWN)).to(torch.int8)
    for origin in ((0.0, 0.0), (1.3, -2.1), (0.0, 0.0)):  # the cached lines are keyed by origin
        got = visibility_cut(state, spec, origin).numpy()
        np.testing.assert_array_equal(got, _visibility_reference(state, spec, origin))
    assert any(k[0] == 0.5 for k in grid._SIGHT_LINES) == bool(keep_table)


def _trace_free_reference(targets, reach, blocked, spec, origin, include_end):
    """trace_free ray by ray and sample by sample (Python loops, the same float32 arithmetic)."""
    from fusionnet.ogm.grid import trace_free  # noqa: F401  (the function under test, for its docstring)

    n, step = spec.cells, spec.resolution / 2
    o = torch.tensor(origin, dtype=targets.dtype)
    max_t = min(float(reach.max()), spec.size * math.sqrt(2) / 2 + abs(origin[0]) + abs(origin[1]))
    ts = torch.arange(0.0, max_t + step, step, dtype=targets.dtype)
    free = torch.zeros(n, n, dtype=torch.int32)
    for r in range(targets.shape[0]):
        d = targets[r] - o
        dn = d / torch.linalg.vector_norm(d).clamp_min(1e-9)
        rc, ie = reach[r], bool(include_end[r])
        for t in ts:
            if not t < rc:
                break
            i = int(torch.floor((o[0] + dn[0] * t + spec.size / 2) / spec.resolution))
            j = int(torch.floor((o[1] + dn[1] * t + spec.size / 2) / spec.resolution))
            inside = 0 <= i < n and 0 <= j < n
            if inside and blocked[i, j]:
                if t < rc - step:
                    break  # the ray stops here
                continue
            if inside and (t < rc - step or ie):
                free[i, j] += 1
        ei, ej, ein = spec.cell_of(targets[r])
        if ie and ein and not blocked[ei, ej]:
            free[ei, ej] += 1
    return free


@pytest.mark.parametrize("spec", [GridSpec(0.5, 12.0), GridSpec(0.004, 12.0)])  # float and int64 cell paths
def test_trace_free_matches_ray_by_ray_reference(spec):
    from fusionnet.ogm.grid import trace_free

    g = torch.Generator().manual_seed(4)
    ang = torch.rand(12, generator=g) * 2 * math.pi
    rng = 1 + torch.rand(12, generator=g) * 7
    targets = torch.stack((rng * torch.cos(ang), rng * torch.sin(ang)), 1)
    include_end = torch.rand(12, generator=g) < 0.5
    n = spec.cells
    blocked = torch.zeros(n, n, dtype=torch.bool)
    i, j, _ = spec.cell_of(torch.tensor([[2.5, 0.4], [-3.0, -2.0], [0.5, 4.5]]))
    blocked[i, j] = True
    for origin in ((0.0, 0.0), (0.3, -0.2)):
        got = trace_free(targets, rng, blocked, spec, origin, include_end, chunk=5)
        ref = _trace_free_reference(targets, rng, blocked, spec, origin, include_end)
        assert got.sum() > 0
        torch.testing.assert_close(got, ref, rtol=0, atol=0)


def test_the_grids_need_the_lidar_height():
    """No default height (the paper's 0.61 m on a KITTI car, 1.73 m, is a wrong grid): a missing or
    non-numeric one is one clear error; numpy and torch scalars are numbers."""

    from fusionnet.geometry.lidar import lidar_height
    from fusionnet.ogm.grid import floor_points

    pts = _wall(5.0)
    for bad in (None, float("nan"), "0.61", True):
        with pytest.raises(ValueError, match="LiDAR height"):
            lidar_grid(pts, bad)
    with pytest.raises(TypeError):
        lidar_grid(pts)  # type: ignore[call-arg]
    assert lidar_height(np.float32(0.5)) == pytest.approx(0.5) and lidar_height(torch.tensor(1.5)) == 1.5
    cam = EquirectangularCamera(64, 32)
    with pytest.raises(ValueError, match="LiDAR height"):
        floor_points(cam, Extrinsics.paper(), None)
    assert torch.equal(lidar_grid(pts, np.float64(H_L)), lidar_grid(pts, H_L))


def test_cell_of_puts_non_finite_points_outside():
    spec = GridSpec(0.5, 4.0)
    inf, nan = float("inf"), float("nan")
    xy = torch.tensor(
        [[0.1, 0.1], [nan, 0.1], [0.1, nan], [inf, 0.0], [-inf, 0.0], [0.0, inf], [1.99, -2.0], [2.0, 0.0]]
    )
    i, j, inside = spec.cell_of(xy)
    assert inside.tolist() == [True, False, False, False, False, False, True, False]
    assert (int(i[0]), int(j[0])) == (4, 4) and (int(i[6]), int(j[6])) == (7, 0)
    assert bool(((i >= 0) & (i < spec.cells) & (j >= 0) & (j < spec.cells)).all())  # indices stay usable
