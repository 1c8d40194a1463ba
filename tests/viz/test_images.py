"""Colour bars and legends: the bar shows the colours colorize gives its end values."""

import cv2
import numpy as np
import pytest

from fusionnet.viz.images import colorize, colour_bar, legend, with_colour_bar


@pytest.mark.parametrize("cmap", [cv2.COLORMAP_TURBO, cv2.COLORMAP_INFERNO])
def test_colour_bar_ends_are_colorize_colours(cmap):
    bar = colour_bar(200, 0.0, 8.0, cmap=cmap)
    ends = colorize(np.array([[8.0, 0.0]]), 0.0, 8.0, cmap)[0]
    top, bottom = bar[8, 8], bar[200 - 9, 8]
    assert np.abs(top.astype(int) - ends[0]).max() <= 3  # hi at the top
    assert np.abs(bottom.astype(int) - ends[1]).max() <= 3  # lo at the bottom


def test_with_colour_bar_keeps_the_panel_and_adds_a_strip():
    panel = np.full((120, 50, 3), 7, np.uint8)
    out = with_colour_bar(panel, 0.0, 1.0, unit="")
    assert out.shape == (120, 50 + 64, 3) and (out[:, :50] == 7).all()


def test_bad_sizes_are_clear_errors():
    with pytest.raises(ValueError, match="at least 20 rows"):
        colour_bar(10, 0.0, 1.0)
    with pytest.raises(ValueError, match="do not fit"):
        legend(30, [("a", (0, 0, 0)), ("b", (1, 1, 1)), ("c", (2, 2, 2))])
    key = legend(60, [("free", (255, 255, 255))])
    assert (key[12, 10] == 255).all()
