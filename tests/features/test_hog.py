import numpy as np
import pytest
import torch
from skimage.feature import hog

from fusionnet.features import HOG, extract_patches, hog_patches


def _patches(n=30, seed=0):
    g = torch.Generator().manual_seed(seed)
    p = torch.rand(n, 16, 16, generator=g, dtype=torch.float64)
    p[0] = 0.5  # flat
    p[1] = torch.linspace(0, 1, 16, dtype=torch.float64)[None].expand(16, 16)  # ramp along columns
    p[2] = torch.linspace(0, 1, 16, dtype=torch.float64)[:, None].expand(16, 16)  # ramp along rows
    return p


def test_equals_skimage_hog_float64():
    p = _patches()
    f = hog_patches(p)
    ref = np.stack(
        [hog(x.numpy(), orientations=9, pixels_per_cell=(8, 8), cells_per_block=(2, 2), block_norm="L2-Hys") for x in p]
    )
    assert f.shape == (30, 36) and f.dtype == torch.float64
    np.testing.assert_allclose(f.numpy(), ref, atol=1e-6)


def test_module_equals_functional_and_shapes():
    img = torch.rand(2, 1, 40, 50, dtype=torch.float64)
    out = HOG()(img)
    assert out.shape == (2, 2, 3, 36)
    assert torch.allclose(out.reshape(-1, 36), hog_patches(extract_patches(img)))
    assert HOG().n_features == 36
    assert hog_patches(torch.rand(3, 16, 16)).dtype == torch.float32


def test_bad_input():
    with pytest.raises(ValueError, match=r"\(P, h, w\)"):
        hog_patches(torch.rand(16, 16))
    with pytest.raises(ValueError, match="fewer than"):
        hog_patches(torch.rand(2, 8, 8))
    with pytest.raises(ValueError, match=r"\(B, 1, H, W\)"):
        extract_patches(torch.rand(1, 3, 32, 32))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_matches_cpu():
    p = _patches().float()
    assert torch.allclose(hog_patches(p.cuda()).cpu(), hog_patches(p), atol=1e-5)
