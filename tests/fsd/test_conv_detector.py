"""The online FCN image detector: its input and cell labels against numpy references, that it learns
a texture (not only a colour) from labels of earlier frames, its calibration and its determinism."""

import numpy as np
import pytest
import torch

from fusionnet.fsd.conv_detector import ConvDetector, FreeSpaceFCN, cell_labels, conv_inputs
from fusionnet.threads import one_thread


def _floor(h, w):
    xy = torch.stack(torch.meshgrid(torch.linspace(1, 6, h), torch.linspace(-3, 3, w), indexing="ij"), -1)
    return xy, torch.ones(h, w, dtype=torch.bool)


def _textured(gen, h=64, w=96, box=None):
    """Floor: smooth grey noise; a hazard box: a fine checkerboard of the same mean brightness (a
    detector that reads colour or brightness alone cannot tell them apart)."""
    base = 120 + 10 * torch.rand(h, w, generator=gen)
    if box is not None:
        i0, j0, s = box
        ii, jj = torch.meshgrid(torch.arange(s), torch.arange(s), indexing="ij")
        base[i0 : i0 + s, j0 : j0 + s] = torch.where((ii + jj) % 2 == 0, 60.0, 190.0)
    rgb = base[..., None].expand(h, w, 3).round().clamp(0, 255).to(torch.uint8)
    labels = torch.ones(h, w, dtype=torch.int8)
    if box is not None:
        labels[i0 : i0 + s, j0 : j0 + s] = 0
    return rgb.contiguous(), labels


def test_inputs_match_a_numpy_reference():
    g = torch.Generator().manual_seed(0)
    rgb = (torch.rand(6, 8, 3, generator=g) * 255).to(torch.uint8)
    xy, floor = _floor(6, 8)
    floor[0, :3] = False
    got = conv_inputs(rgb, xy, floor).numpy()
    x = rgb.numpy().astype(np.float64).transpose(2, 0, 1) / 255
    ref_c = (x - x.mean((1, 2), keepdims=True)) / max(x.std(ddof=1) * 2, 0.04)
    d = np.hypot(xy[..., 0].numpy(), xy[..., 1].numpy())
    ref_d = np.where(floor.numpy(), np.log(np.maximum(d, 0.05)) / 2, 0)
    np.testing.assert_allclose(got[:3], ref_c, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(got[3], ref_d, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(got[4], floor.numpy().astype(np.float32))


def test_cell_labels_match_a_numpy_reference():
    g = torch.Generator().manual_seed(1)
    labels = (torch.randint(-1, 2, (10, 14), generator=g)).to(torch.int8)
    got = cell_labels(labels, 4).numpy()
    lab = np.full((12, 16), -1)
    lab[:10, :14] = labels.numpy()
    ref = np.full((3, 4), -1)
    for i in range(3):
        for j in range(4):
            b = lab[4 * i : 4 * i + 4, 4 * j : 4 * j + 4]
            occ, free = (b == 0).mean(), (b == 1).mean()
            ref[i, j] = 0 if occ >= 0.5 else (1 if free >= 0.5 and occ == 0 else -1)
    np.testing.assert_array_equal(got, ref)


def test_space_to_depth_keeps_every_pixel():
    x = torch.arange(2 * 5 * 6 * 7, dtype=torch.float32).reshape(2, 5, 6, 7)
    cells = FreeSpaceFCN(stride=2).cells(x)
    assert cells.shape == (2, 20, 3, 4)
    assert torch.equal(cells[0, 0 * 4 + 1, 1, 2], x[0, 0, 2, 5])  # channel c, offset (0, 1) of cell (1, 2)


def test_learns_a_texture_from_earlier_frames_and_is_calibrated():
    g = torch.Generator().manual_seed(2)
    det = ConvDetector(stride=2, steps=20, batch=8, crop=16, warmup=150, buffer_frames=6)
    xy, floor = _floor(64, 96)
    rgb, _ = _textured(g, box=(20, 30, 16))
    first = det.predict(det.features(rgb, xy, floor), floor)
    assert torch.equal(first, torch.full_like(first, 0.5))  # nothing learnt yet
    boxes = [(8, 10, 16), (30, 60, 16), (40, 20, 12), (10, 70, 14), (36, 44, 16), (20, 6, 12)]
    for box in boxes:
        rgb, labels = _textured(g, box=box)
        det.learn(det.features(rgb, xy, floor), labels)
    rgb, truth = _textured(g, box=(24, 40, 16))  # a new frame, the hazard where it never was
    p = det.predict(det.features(rgb, xy, floor), floor)
    acc = float(((p > 0.5) == (truth == 1)).float().mean())
    assert acc > 0.95, acc
    assert float(p[28:36, 44:52].mean()) < 0.3 and float(p[:10, :20].mean()) > 0.8
    assert det.reliability > 0  # the held-out Platt fit found the logit informative
    off = det.predict(det.features(rgb, xy, floor), torch.zeros_like(floor))
    assert float(off.abs().max()) == 0.0  # no floor ray: never free


def test_same_result_with_one_and_two_threads():
    def run(n):
        before = torch.get_num_threads()
        torch.set_num_threads(n)
        try:
            g = torch.Generator().manual_seed(3)
            det = ConvDetector(stride=2, steps=3, crop=16)
            xy, floor = _floor(48, 64)
            with one_thread(torch.device("cpu")):
                for box in ((5, 5, 12), (20, 30, 12), (10, 40, 10)):
                    rgb, labels = _textured(g, 48, 64, box)
                    det.learn(det.features(rgb, xy, floor), labels)
                return det.predict(det.features(rgb, xy, floor), floor)
        finally:
            torch.set_num_threads(before)

    assert torch.equal(run(1), run(2))


def test_one_class_only_learns_nothing_and_no_labels_is_a_no_op():
    det = ConvDetector(stride=2, steps=2, crop=8)
    xy, floor = _floor(16, 16)
    rgb = torch.full((16, 16, 3), 120, dtype=torch.uint8)
    cells = det.features(rgb, xy, floor)
    det.learn(cells, torch.full((16, 16), -1, dtype=torch.int8))
    det.learn(cells, torch.ones(16, 16, dtype=torch.int8))
    assert not det.trained and float(det.predict(cells, floor).mean()) == 0.5


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"stride": 0}, "stride"),
        ({"steps": -1}, "steps"),
        ({"lr": 0}, "lr"),
        ({"lr": float("nan")}, "lr"),
        ({"crop": 2}, "crop"),
        ({"width": True}, "width"),
        ({"warmup": -1}, "warmup"),
    ],  # fmt: skip
)
def test_bad_settings_are_one_clear_error(kw, match):
    with pytest.raises(ValueError, match=match):
        ConvDetector(**kw)


def test_bad_input_is_one_clear_error():
    with pytest.raises(ValueError, match="rgb"):
        conv_inputs(torch.zeros(4, 4), torch.zeros(4, 4, 2), torch.ones(4, 4, dtype=torch.bool))
    with pytest.raises(ValueError, match="do not match"):
        conv_inputs(torch.zeros(4, 4, 3), torch.zeros(4, 5, 2), torch.ones(4, 4, dtype=torch.bool))
