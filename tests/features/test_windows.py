"""Integral-image window means against kornia's box filter (an independent implementation)."""

import kornia
import pytest
import torch

from fusionnet.features.windows import integral_image, window_means
from fusionnet.fsd.selfsup import SCALES, floor_scale, pixel_features


@pytest.mark.parametrize("mode,kornia_mode", [("replicate", "replicate"), ("reflect", "reflect")])
def test_constant_radius_matches_kornia_box_blur(mode, kornia_mode):
    x = torch.rand(3, 23, 31, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    table = integral_image(x, 7, mode=mode)
    for r in (0, 1, 3, 7):
        ref = kornia.filters.box_blur(x[None], (2 * r + 1, 2 * r + 1), border_type=kornia_mode)[0]
        torch.testing.assert_close(window_means(table, 7, r), ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("height", [17, 150])  # one block of rows, and three (the last one partial)
def test_per_pixel_radius_is_each_pixels_own_box(height, threads):
    from fusionnet.threads import one_thread

    g = torch.Generator().manual_seed(1)
    x = torch.rand(2, height, 19, generator=g, dtype=torch.float64)
    radius = torch.randint(0, 5, (height, 19), generator=g)
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        with one_thread(torch.device("cpu")):  # as the online detector calls it: blocks on the pool
            got = window_means(integral_image(x, 4), 4, radius)
    finally:
        torch.set_num_threads(before)
    boxes = torch.stack(
        [kornia.filters.box_blur(x[None], (2 * r + 1,) * 2, border_type="replicate")[0] for r in range(5)]
    )
    ref = boxes.gather(0, radius[None, None].expand(1, 2, height, 19))[0]
    torch.testing.assert_close(got, ref, rtol=1e-12, atol=1e-12)
    assert window_means(torch.zeros(2, 9, 28, dtype=torch.float64), 4, radius[:0]).shape == (2, 0, 19)
    with pytest.raises(ValueError, match="empty image"):
        integral_image(x[:, :0], 4)


def test_window_means_bad_input():
    table = integral_image(torch.zeros(1, 4, 5), 2)
    with pytest.raises(ValueError, match="radii"):
        window_means(table, 2, torch.full((4, 5), 3))
    with pytest.raises(ValueError, match="radius"):
        window_means(table, 2, -1)
    with pytest.raises(ValueError, match="does not match"):
        window_means(table, 2, torch.zeros(4, 6, dtype=torch.long))
    with pytest.raises(ValueError, match="H, W"):
        integral_image(torch.zeros(5), 1)


def test_pixel_features_windows_equal_kornia_at_every_scale():
    """The window features equal kornia's replicate-padded box blur at the scale each pixel picks
    (nearest in log to the metric window), the fine ones the 3 x 3 blur."""
    g = torch.Generator().manual_seed(2)
    H, W = 60, 60
    rgb = (torch.rand(H, W, 3, generator=g) * 255).to(torch.uint8)
    r = torch.linspace(0.2, 2.0, H)[:, None].expand(H, W)  # fine floor steps: windows of 5 to 33 pixels
    a = torch.linspace(-0.5, 0.5, W)[None].expand(H, W)
    xy = torch.stack((r * a.cos(), r * a.sin()), -1)
    floor = torch.ones(H, W, dtype=torch.bool)
    feats = pixel_features(rgb, xy, floor, window=0.25)
    x = (rgb.float() / 255).permute(2, 0, 1)[None]
    blurs = torch.stack([kornia.filters.box_blur(x, (k, k), border_type="replicate")[0] for k in SCALES])
    px = (0.25 / floor_scale(xy, floor)).clamp(1, SCALES[-1])
    pick = (px.log()[None] - torch.tensor(SCALES, dtype=torch.float32).log()[:, None, None]).abs().argmin(0)
    ref_win = blurs.gather(0, pick[None, None].expand(1, 3, H, W))[0]
    torch.testing.assert_close(feats[:3], blurs[0], rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(feats[3:6], ref_win, rtol=1e-5, atol=1e-6)
    assert len(pick.unique()) >= 3  # the test exercises several scales
