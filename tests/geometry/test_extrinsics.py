import math

import numpy as np
import pytest
import torch

from fusionnet.geometry import (
    Extrinsics,
    cartesian_to_polar,
    lidar_to_camera_angles,
    polar_to_cartesian,
)


def _random_returns(n=2000, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.uniform(1.0, 60.0, n)
    beta = np.deg2rad(rng.uniform(-15, 15, n))
    gamma = np.deg2rad(rng.uniform(-80, 80, n))  # in front: d cos(beta) cos(gamma) > dx
    return d, beta, gamma


@pytest.mark.parametrize("params", [(0.55, 0.61, 0.50, 0.07), (1.2, 0.4, -0.3, -0.2)])
def test_matches_printed_equations_3_and_corrected_5(params):
    h_c, h_l, dx, dy = params
    d, b, g = _random_returns()
    alpha, gamma_c = lidar_to_camera_angles(torch.tensor(d), torch.tensor(b), torch.tensor(g), h_c, h_l, dx, dy)
    den = d * np.cos(b) * np.cos(g) - dx
    gamma_ref = np.arctan2(d * np.cos(b) * np.sin(g) - dy, den)  # eq. (5) with the sign corrected
    tan_alpha = ((h_c - h_l) + d * np.sin(b)) * np.cos(gamma_ref) / den  # eq. (3)
    keep = den > 0.5
    assert keep.mean() > 0.9
    np.testing.assert_allclose(gamma_c.numpy()[keep], gamma_ref[keep], atol=1e-9)
    np.testing.assert_allclose(np.tan(alpha.numpy())[keep], tan_alpha[keep], atol=1e-9, rtol=1e-9)


def test_matches_vector_form_and_general_extrinsics():
    dn, bn, gn = _random_returns(seed=3)
    d, b, g = torch.tensor(dn), torch.tensor(bn), torch.tensor(gn)
    alpha, gamma_c = lidar_to_camera_angles(d, b, g, 0.55, 0.61, 0.5, 0.07)
    # independent vector form: c = p - t, with numpy
    d, b, g = dn, bn, gn
    p = np.stack([d * np.cos(b) * np.cos(g), d * np.cos(b) * np.sin(g), -d * np.sin(b)], 1)
    c = p - np.array([0.5, 0.07, 0.55 - 0.61])
    r = np.linalg.norm(c, axis=1)
    np.testing.assert_allclose(alpha.numpy(), np.arcsin(-c[:, 2] / r), atol=1e-9)
    np.testing.assert_allclose(gamma_c.numpy(), np.arctan2(c[:, 1], c[:, 0]), atol=1e-9)
    # the paper form is a general 4x4 transform with R = I, t = -(dx, dy, h_c - h_l)
    e = Extrinsics.paper()
    m = np.eye(4)
    m[:3, 3] = -np.array([0.5, 0.07, -0.06])
    np.testing.assert_allclose(e.matrix.numpy(), m, atol=1e-15)
    _, a2, g2 = cartesian_to_polar(
        Extrinsics(torch.from_numpy(m)).apply(polar_to_cartesian(*(torch.tensor(v) for v in (d, b, g))))
    )
    np.testing.assert_allclose(a2.numpy(), np.arcsin(-c[:, 2] / r), atol=1e-9)
    np.testing.assert_allclose(g2.numpy(), gamma_c.numpy(), atol=1e-9)


def test_signs_of_each_offset():
    d, b, g = (torch.tensor(v, dtype=torch.float64) for v in (10.0, 0.0, 0.0))
    a0, g0 = lidar_to_camera_angles(d, b, g, 0.61, 0.61, 0.0, 0.0)
    assert abs(a0) < 1e-15 and abs(g0) < 1e-15
    # camera to the left (dy > 0): a point straight ahead of the LiDAR appears to the right
    assert lidar_to_camera_angles(d, b, g, 0.61, 0.61, 0.0, 0.07)[1] < 0
    # camera lower than the LiDAR: the point appears above the camera horizon (alpha < 0)
    assert lidar_to_camera_angles(d, b, g, 0.55, 0.61, 0.0, 0.0)[0] < 0
    # camera forward (dx > 0): an off-axis point's longitude grows
    _, gl = lidar_to_camera_angles(d, b, torch.tensor(0.3, dtype=torch.float64), 0.61, 0.61, 0.5, 0.0)
    assert gl > 0.3


def test_dtype_broadcast_and_gradcheck():
    a, g = lidar_to_camera_angles(torch.ones(4, 1), torch.zeros(1, 3), torch.zeros(3))
    assert a.shape == (4, 3) and a.dtype == torch.float32
    d = torch.tensor([5.0, 7.0], dtype=torch.float64, requires_grad=True)
    b = torch.tensor([0.1, -0.2], dtype=torch.float64, requires_grad=True)
    y = torch.tensor([0.3, 0.5], dtype=torch.float64, requires_grad=True)
    hc = torch.tensor(0.55, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda *x: lidar_to_camera_angles(*x, 0.61, 0.5, 0.07), (d, b, y, hc))


def test_rotation_and_inverse():
    e = Extrinsics.paper(rpy=(0.01, -0.02, 0.03))
    p = torch.randn(10, 3, dtype=torch.float64)
    assert torch.allclose(e.inverse().apply(e.apply(p)), p, atol=1e-12)
    assert torch.allclose(e.camera_centre, torch.tensor([0.5, 0.07, -0.06], dtype=torch.float64), atol=1e-12)


def test_bad_matrices():
    with pytest.raises(ValueError, match="4x4"):
        Extrinsics(torch.eye(3))
    m = torch.eye(4)
    m[0, 0] = 2
    with pytest.raises(ValueError, match="orthonormal"):
        Extrinsics(m)
    m = torch.eye(4)
    m[3, 0] = 1
    with pytest.raises(ValueError, match="last row"):
        Extrinsics(m)
    m = torch.eye(4)
    m[0, 3] = math.nan
    with pytest.raises(ValueError, match="non-finite"):
        Extrinsics(m)
