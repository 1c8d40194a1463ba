import math

import pytest
import torch

from fusionnet.fsd import free_from_depth, free_probability, height_above_floor
from fusionnet.geometry import EquirectangularCamera, PinholeCamera

H_C = 0.55


def _floor_depth(cam):
    """Exact range to the floor (z = -H_C in the camera frame) for each pixel; 0 above the horizon."""
    rays = cam.rays(torch.float64)
    down = -rays[..., 2]
    return torch.where(down > 1e-3, H_C / down.clamp_min(1e-3), torch.zeros_like(down))


def test_floor_is_free_and_obstacles_are_not():
    cam = EquirectangularCamera(64, 32)
    depth = _floor_depth(cam)
    free = free_from_depth(depth, cam, H_C)
    assert torch.equal(free, depth > 0)
    assert torch.allclose(
        height_above_floor(depth, cam, H_C)[depth > 0], torch.zeros(1, dtype=torch.float64), atol=1e-9
    )
    # a surface 10 cm above the floor is not free; 3 cm is
    for lift, expect in ((0.10, False), (0.03, True)):
        d = torch.where(depth > 0, depth * (H_C - lift) / H_C, depth)
        assert bool(free_from_depth(d, cam, H_C)[depth > 0].all()) is expect


def test_probabilistic_rule_limits():
    cam = EquirectangularCamera(64, 32)
    depth = _floor_depth(cam)
    m = depth > 0
    tiny = free_probability(depth, torch.full_like(depth, 1e-12), cam, H_C)
    assert (tiny[m] > 0.999).all() and (tiny[~m] == 0).all()
    # huge uncertainty: P(|h| < tau) -> about 2 tau / (sqrt(2 pi) s)
    big = free_probability(depth, torch.full_like(depth, 100.0), cam, H_C)
    assert (big[m] < 0.2).all()
    # one pixel by hand: straight down (alpha = 90 deg), depth ~ N(0.55, 0.05^2): h ~ N(0, 0.05^2)
    p = free_probability(
        torch.tensor([[H_C]], dtype=torch.float64),
        torch.tensor([[0.0025]], dtype=torch.float64),
        EquirectangularCamera(1, 1, (-1, 1), (89.0, 90.0)),
        H_C,
        tau=0.05,
    )
    assert p.item() == pytest.approx(math.erf(1 / math.sqrt(2)), abs=2e-3)


def test_pinhole_up_direction_and_bad_shapes():
    K = torch.tensor([[100.0, 0, 32], [0, 100.0, 24], [0, 0, 1]])
    cam = PinholeCamera(K, 64, 48)
    rays = cam.rays(torch.float64)
    depth = torch.where(rays[..., 1] > 1e-3, H_C / rays[..., 1].clamp_min(1e-3), torch.zeros_like(rays[..., 1]))
    free = free_from_depth(depth, cam, H_C)
    assert torch.equal(free, depth > 0) and free[-1].all() and not free[0].any()
    with pytest.raises(ValueError, match="does not match the camera"):
        free_from_depth(depth[:-1], cam, H_C)
    with pytest.raises(ValueError, match="variance"):
        free_probability(depth, depth[:-1], cam, H_C)
