import math

import pytest
import torch

from fusionnet.geometry import (
    EquirectangularCamera,
    Extrinsics,
    project_points,
    project_to_depth_map,
)


def _naive_depth_map(points, cam, ext):
    """Plain loop: each valid point writes its depth if nearer than what is there."""
    pr = project_points(points, cam, ext)
    out = torch.zeros(cam.height, cam.width, dtype=points.dtype)
    for i in range(points.shape[0]):
        if pr.valid[i]:
            r, c = pr.row[i], pr.col[i]
            if out[r, c] == 0 or pr.depth[i] < out[r, c]:
                out[r, c] = pr.depth[i]
    return out


def test_nearest_wins_matches_loop():
    cam = EquirectangularCamera(40, 20)
    ext = Extrinsics.paper()
    g = torch.Generator().manual_seed(0)
    pts = torch.randn(3000, 3, generator=g, dtype=torch.float64) * 5
    depth = project_to_depth_map(pts, cam, ext)
    assert torch.equal(depth, _naive_depth_map(pts, cam, ext))
    assert (depth > 0).sum() > 200  # many pixels collect several points


def test_index_map_points_to_winner():
    cam = EquirectangularCamera(40, 20)
    pts = torch.randn(500, 3, dtype=torch.float64) * 3
    depth, index = project_to_depth_map(pts, cam, None, return_index=True)
    hit = index >= 0
    assert torch.equal(hit, depth > 0)
    assert torch.allclose(torch.linalg.vector_norm(pts[index[hit]], dim=1), depth[hit])


def test_nan_inf_dropped_empty_cloud_and_dtype():
    cam = EquirectangularCamera(40, 20)
    pts = torch.tensor([[5.0, 0, 0], [math.nan, 0, 0], [math.inf, 1, 1], [4.0, 0.0, 0.0]])
    d = project_to_depth_map(pts, cam)
    assert d.dtype == torch.float32 and torch.isfinite(d).all()
    assert (d > 0).sum() == 1 and d.max() == 4.0
    empty = project_to_depth_map(torch.zeros(0, 3), cam)
    assert empty.shape == (20, 40) and (empty == 0).all()


def test_batched_with_lengths_equals_unbatched():
    cam = EquirectangularCamera(32, 16)
    a = torch.randn(100, 3) * 4
    b = torch.randn(60, 3) * 4
    padded = torch.zeros(2, 100, 3)
    padded[0], padded[1, :60] = a, b
    padded[1, 60:] = 0.5  # garbage that must be ignored
    out = project_to_depth_map(padded, cam, lengths=torch.tensor([100, 60]))
    assert torch.equal(out[0], project_to_depth_map(a, cam)) and torch.equal(out[1], project_to_depth_map(b, cam))


def test_bad_shapes():
    cam = EquirectangularCamera(32, 16)
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        project_to_depth_map(torch.zeros(10, 4), cam)
    with pytest.raises(ValueError, match="lengths"):
        project_to_depth_map(torch.zeros(2, 10, 3), cam, lengths=torch.tensor([1, 2, 3]))
    with pytest.raises(ValueError, match="both height and width"):
        project_to_depth_map(torch.zeros(10, 3), cam, height=5)
    with pytest.raises(TypeError):
        project_to_depth_map([[1.0, 2.0, 3.0]], cam)
