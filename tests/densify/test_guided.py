"""Guided normalised convolution: the integral-image guided filter equals kornia's, the fill is
dense, finite and within the data's range, and it follows grey-level edges."""

import kornia
import pytest
import torch

from fusionnet.densify import GuidedDensifier, box_mean, guided_fill, guided_filter


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_box_mean_and_guided_filter_equal_kornia(dtype):
    g = torch.Generator().manual_seed(0)
    guide = torch.rand(2, 1, 40, 57, generator=g, dtype=dtype)
    x = torch.rand(2, 1, 40, 57, generator=g, dtype=dtype) * 10
    tol = 1e-4 if dtype == torch.float32 else 1e-10
    ref = kornia.filters.box_blur(x, (7, 7), border_type="reflect")
    assert torch.allclose(box_mean(x, 3), ref, atol=tol)
    out = guided_filter(guide, x, 5, 1e-2)
    ref = kornia.filters.guided_blur(guide, x, 11, 1e-2, border_type="reflect")
    assert out.dtype == dtype and torch.allclose(out, ref, atol=tol * 10)


def test_fill_dense_in_range_and_edge_aware():
    H, W = 64, 96
    grey = torch.full((1, 1, H, W), 0.2)
    grey[..., :, W // 2 :] = 0.8  # an edge the depth shares
    truth = torch.where(torch.arange(W) < W // 2, 3.0, 9.0).expand(1, 1, H, W)
    sparse = torch.zeros(1, 1, H, W)
    sparse[..., ::6, ::5] = truth[..., ::6, ::5]
    out, var = GuidedDensifier(31, 1e-2)(grey, sparse)
    assert var is None and out.shape == sparse.shape and torch.isfinite(out).all()
    assert out.min() >= 3.0 - 1e-5 and out.max() <= 9.0 + 1e-5
    blind = guided_fill(torch.zeros_like(grey), sparse, 15, 1e-2)  # a flat guide smooths across the edge
    err, err_blind = (out - truth).abs().mean(), (blind - truth).abs().mean()
    assert err < 0.1 and err < 0.2 * err_blind


def test_errors():
    with pytest.raises(ValueError, match="odd"):
        GuidedDensifier(30)
    with pytest.raises(ValueError, match="eps"):
        GuidedDensifier(31, 0.0)
    with pytest.raises(ValueError, match="radius"):
        box_mean(torch.zeros(1, 1, 8, 8), 8)
