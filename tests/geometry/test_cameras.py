import math

import cv2
import numpy as np
import pytest
import torch

from fusionnet.geometry import EquirectangularCamera, PinholeCamera


def test_equirectangular_pixel_formula():
    cam = EquirectangularCamera(240, 180)
    # straight ahead -> image centre; 90 deg left -> left quarter; floor direction -> bottom
    pts = torch.tensor([[1.0, 0, 0], [0, 1.0, 0], [0.001, 0, -1.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    uv, r, ok = cam.project(pts)
    assert ok[:3].all()
    assert uv[0].tolist() == pytest.approx([120.0, 90.0])
    assert uv[1, 0] == pytest.approx(240 * (120 - 90) / 240)  # left of the robot is the left of the image
    assert uv[2, 1] > 179  # the floor is at the bottom
    assert uv[3, 1] == pytest.approx(0.0)  # zenith is row 0
    assert torch.allclose(r, torch.tensor([1.0, 1.0, math.hypot(0.001, 1.0), 1.0], dtype=torch.float64))


def test_equirectangular_outside_fov_is_invalid_not_wrapped():
    cam = EquirectangularCamera(240, 180, (-120, 120), (-30, 60))
    pts = torch.tensor([[-1.0, 0.01, 0], [-1.0, -0.01, 0], [1.0, 0, 1.0], [0, 0, 0], [math.nan, 0, 0]])
    _, _, ok = cam.project(pts)
    assert not ok.any()


@pytest.mark.parametrize("cam", [EquirectangularCamera(64, 32), EquirectangularCamera(50, 20, (-60, 90), (-20, 45))])
def test_equirectangular_round_trip(cam):
    uv = cam.pixel_grid(torch.float64)
    depth = torch.rand(uv.shape[:2], dtype=torch.float64) * 20 + 0.5
    pts = cam.unproject(uv, depth)
    uv2, d2, ok = cam.project(pts)
    assert ok.all()
    assert torch.allclose(uv2, uv, atol=1e-9) and torch.allclose(d2, depth, atol=1e-9)
    row, col = cam.pixel_index(uv2)
    assert (row == torch.arange(cam.height)[:, None]).all() and (col == torch.arange(cam.width)).all()


def test_equirectangular_gradcheck():
    cam = EquirectangularCamera(64, 32)
    p = torch.tensor([[3.0, 1.0, -0.5], [2.0, -1.0, 0.4]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda x: cam.project(x)[0], (p,))
    uv = torch.tensor([[10.3, 7.2]], dtype=torch.float64, requires_grad=True)
    dep = torch.tensor([4.0], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(cam.unproject, (uv, dep))


def _pinhole(dist=None):
    K = torch.tensor([[700.0, 0.0, 610.0], [0.0, 690.0, 180.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    return PinholeCamera(K, 1224, 370, dist)


def test_pinhole_matches_opencv_projectpoints_with_distortion():
    dist = [-0.2, 0.05, 0.001, -0.0015, 0.01]
    cam = _pinhole(dist)
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-3, 3, 500), rng.uniform(-1, 1, 500), rng.uniform(4, 30, 500)]
    uv, z, _ = cam.project(torch.from_numpy(pts))
    ref, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), cam.K.numpy(), np.array(dist))
    np.testing.assert_allclose(uv.numpy(), ref[:, 0], atol=1e-6)
    np.testing.assert_allclose(z.numpy(), pts[:, 2])


@pytest.mark.parametrize("dist", [None, [-0.1, 0.02, 0.0005, -0.0005, 0.0]])
def test_pinhole_round_trip(dist):
    cam = _pinhole(dist)
    uv = cam.pixel_grid(torch.float64)[::17, ::23]
    depth = torch.rand(uv.shape[:2], dtype=torch.float64) * 30 + 1
    uv2, z, ok = cam.project(cam.unproject(uv, depth))
    assert ok.all()
    assert torch.allclose(uv2, uv, atol=1e-6) and torch.allclose(z, depth, atol=1e-9)


def test_pinhole_behind_and_outside_invalid():
    cam = _pinhole()
    pts = torch.tensor([[0.0, 0.0, -5.0], [0.0, 0.0, 0.0], [100.0, 0, 1.0], [0.1, 0.1, 5.0], [math.inf, 0, 1]])
    _, _, ok = cam.project(pts)
    assert ok.tolist() == [False, False, False, True, False]


def test_pinhole_gradcheck_and_dtype():
    cam = _pinhole([-0.1, 0.01, 0, 0, 0])
    p = torch.tensor([[0.3, -0.2, 5.0]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda x: cam.project(x)[0], (p,))
    uv, z, _ = cam.project(torch.tensor([[0.3, -0.2, 5.0]], dtype=torch.float32))
    assert uv.dtype == torch.float32 and z.dtype == torch.float32


def test_pinhole_bad_input():
    with pytest.raises(ValueError, match="3x3"):
        PinholeCamera(torch.eye(2), 10, 10)
    with pytest.raises(ValueError, match="translation column"):
        PinholeCamera(torch.tensor([[1.0, 0, 0, 5], [0, 1.0, 0, 0], [0, 0, 1.0, 0]]), 10, 10)
    with pytest.raises(ValueError, match="4 or 5"):
        PinholeCamera(torch.eye(3), 10, 10, [0.1, 0.2])
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 3\)"):
        _pinhole().project(torch.zeros(5, 2))


def test_resized_cameras_keep_geometry():
    cam = _pinhole()
    small = cam.resized(612, 185)
    p = torch.tensor([[1.0, 0.5, 10.0]], dtype=torch.float64)
    uv, _, _ = cam.project(p)
    uvs, _, _ = small.project(p)
    assert torch.allclose((uvs + 0.5) * 2, uv + 0.5, atol=1e-6)
    eq = EquirectangularCamera(100, 50).resized(200, 100)
    assert (eq.width, eq.height) == (200, 100)
