import math

import numpy as np
import pytest
import torch

from fusionnet.geometry import (
    VLP16,
    cartesian_to_polar,
    estimate_rings,
    get_lidar_model,
    polar_to_cartesian,
)
from tests.conftest import VLP16_ROOT, need


def test_polar_cartesian_convention():
    # beta > 0 is below the horizon, gamma > 0 to the left
    p = polar_to_cartesian(
        torch.tensor(2.0, dtype=torch.float64),
        torch.tensor(math.radians(30), dtype=torch.float64),
        torch.tensor(math.radians(90), dtype=torch.float64),
    )
    assert p[1] > 1.7 and p[2] < 0 and abs(p[0]) < 1e-12
    assert torch.allclose(p[2], torch.tensor(-1.0, dtype=torch.float64))


def test_polar_round_trip():
    g = torch.Generator().manual_seed(1)
    d = torch.rand(1000, generator=g, dtype=torch.float64) * 50 + 0.5
    b = (torch.rand(1000, generator=g, dtype=torch.float64) - 0.5) * 2.0
    y = (torch.rand(1000, generator=g, dtype=torch.float64) - 0.5) * 6.2
    d2, b2, y2 = cartesian_to_polar(polar_to_cartesian(d, b, y))
    assert torch.allclose(d, d2, atol=1e-12) and torch.allclose(b, b2, atol=1e-12) and torch.allclose(y, y2, atol=1e-12)


def test_vlp16_table_and_blind_spot():
    assert VLP16.n_beams == 16 and VLP16.n_azimuth == 3600
    assert VLP16.elevations_deg[0] == -15 and VLP16.elevations_deg[-1] == 15
    assert VLP16.blind_spot_range() == pytest.approx(0.61 / math.tan(math.radians(15)))
    assert VLP16.blind_spot_range() == pytest.approx(2.28, abs=0.01)
    beta, gamma = VLP16.scan_angles()
    assert beta.shape == (16, 3600) and gamma.shape == (16, 3600)
    assert VLP16.n_beams * VLP16.n_azimuth == 57600
    with pytest.raises(ValueError, match="unknown LiDAR"):
        get_lidar_model("hdl128")
    assert get_lidar_model("HDL-64E").n_beams == 64


def test_estimate_rings_matches_recorded_ring_field():
    from fusionnet.data.readers.vlp16_sample import read_vlp16_sample

    f = read_vlp16_sample(need(VLP16_ROOT))
    est = estimate_rings(f.points, 16)
    assert (est == f.ring).float().mean() > 0.999
    # the recorded ring agrees with the VLP-16 elevation table
    assert (VLP16.ring_of(f.points) == f.ring).float().mean() > 0.999


def test_estimate_rings_bad_input():
    with pytest.raises(ValueError, match="shape"):
        estimate_rings(torch.zeros(10, 2), 16)
    with pytest.raises(ValueError, match="rings"):
        estimate_rings(torch.tensor(np.array([[1.0, 0, 0]] * 50, dtype=np.float32)), 16)
    assert estimate_rings(torch.zeros(0, 3), 16).numel() == 0
