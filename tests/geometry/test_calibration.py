import numpy as np
import pytest
import torch

from fusionnet.geometry import (
    EquirectangularCamera,
    Extrinsics,
    calibrate_extrinsics,
    target_circle_centres,
)

TRUE = dict(h_c=0.57, h_l=0.63, dx=0.46, dy=0.09)


def _correspondences(noise_px=0.3, noise_m=0.005, rpy=(0.0, 0.0, 0.0), seed=0):
    rng = np.random.default_rng(seed)
    cam = EquirectangularCamera(1024, 512)
    ext = Extrinsics.paper(**TRUE, rpy=rpy)
    centres = [(2.5, 0.8, 0.1), (3.0, -0.6, -0.2), (4.0, 0.0, 0.3), (2.2, 1.5, 0.0), (3.5, -1.8, 0.4)]
    pts = torch.cat([target_circle_centres(c, yaw=0.1) for c in centres])
    uv, _, ok = cam.project(ext.apply(pts))
    assert ok.all()
    pix = uv + torch.from_numpy(rng.normal(0, noise_px, uv.shape))
    pts_obs = pts + torch.from_numpy(rng.normal(0, noise_m, pts.shape))
    floor = torch.from_numpy(
        np.c_[rng.uniform(3, 8, 200), rng.uniform(-2, 2, 200), -TRUE["h_l"] + rng.normal(0, 0.01, 200)]
    )
    return cam, pts_obs, pix, floor


def test_target_geometry():
    c = target_circle_centres((3.0, 0.0, 0.0))
    d = torch.cdist(c, c)
    assert d[0, 1] == pytest.approx(0.375) and d[1, 2] == pytest.approx(0.265)


def test_recovers_parameters_from_noisy_correspondences():
    cam, pts, pix, floor = _correspondences()
    res = calibrate_extrinsics(pts, pix, cam, floor_points=floor)
    assert res.success
    assert res.h_l == pytest.approx(TRUE["h_l"], abs=0.005)
    assert res.h_c == pytest.approx(TRUE["h_c"], abs=0.02)
    assert res.dx == pytest.approx(TRUE["dx"], abs=0.03)
    assert res.dy == pytest.approx(TRUE["dy"], abs=0.02)
    assert res.rms_px < 1.0 < res.initial_rms_px
    assert res.residuals_px.shape == (20,)


def test_recovers_small_rotation():
    rpy = (0.01, -0.02, 0.015)
    cam, pts, pix, floor = _correspondences(noise_px=0.2, noise_m=0.002, rpy=rpy, seed=2)
    res = calibrate_extrinsics(pts, pix, cam, estimate_rotation=True, floor_points=floor)
    np.testing.assert_allclose(res.rpy, rpy, atol=4e-3)
    assert res.rms_px < 0.5


def test_bad_input():
    cam, pts, pix, _ = _correspondences()
    with pytest.raises(ValueError, match="pixels must have shape"):
        calibrate_extrinsics(pts, pix[:-1], cam)
    with pytest.raises(ValueError, match="at least"):
        calibrate_extrinsics(pts[:1], pix[:1], cam)
    bad = pix.clone()
    bad[0, 0] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        calibrate_extrinsics(pts, bad, cam)
    with pytest.raises(ValueError, match="unknown initial"):
        calibrate_extrinsics(pts, pix, cam, initial={"hc": 0.5})
