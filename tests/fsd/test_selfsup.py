"""The self-supervised detector and the probabilistic fusion against scikit-learn references."""

import numpy as np
import pytest
import torch
from sklearn.linear_model import LogisticRegression
from sklearn.neighbors import KNeighborsClassifier

from fusionnet.fsd.fusion_model import TERMS, ZONES, FusionModel, design
from fusionnet.fsd.selfsup import SelfSupervisedDetector, newton_logistic, pixel_features


def test_knn_vote_matches_scikit_learn():
    g = torch.Generator().manual_seed(0)
    det = SelfSupervisedDetector(per_frame=400, bank=400, k=7, stride=1)
    feats = torch.rand(12, 20, 20, generator=g)
    labels = (feats[0] > 0.5).to(torch.int8)
    det.learn(feats, labels)
    xb, yb, mu, sd = det._bank
    q = torch.rand(5000, 12, generator=g)  # more than two blocks of the vote (VOTE_BLOCK), the last partial
    got = det.scores(q)
    ref = KNeighborsClassifier(7).fit(xb.numpy(), yb.numpy())
    _, idx = ref.kneighbors(((q - mu) / sd).clamp(-4, 4).numpy())
    nf = yb.numpy()[idx].sum(1)
    np.testing.assert_allclose(got.numpy(), np.log((nf + 0.5) / (7 - nf + 0.5)), rtol=1e-6)


def test_detector_learns_a_floor_colour_and_is_causal():
    g = torch.Generator().manual_seed(1)
    det = SelfSupervisedDetector(per_frame=600, bank=600, k=9, stride=2)
    rgb = (torch.rand(32, 32, 3, generator=g) * 40 + 100).to(torch.uint8)
    rgb[10:20, 10:20] = torch.tensor([200, 30, 30], dtype=torch.uint8)  # a red obstacle
    xy = torch.stack(torch.meshgrid(torch.linspace(1, 5, 32), torch.linspace(-2, 2, 32), indexing="ij"), -1)
    floor = torch.ones(32, 32, dtype=torch.bool)
    feats = pixel_features(rgb, xy, floor)
    first = det.predict(feats, floor)
    assert torch.equal(first, torch.full_like(first, 0.5))  # nothing learnt yet
    labels = torch.ones(32, 32, dtype=torch.int8)
    labels[10:20, 10:20] = 0
    det.learn(feats, labels)
    p = det.predict(feats, floor)
    assert float(p[14, 14]) < 0.2 and float(p[2, 2]) > 0.8
    off = det.predict(feats, torch.zeros_like(floor))
    assert float(off.abs().max()) == 0.0  # no floor ray: never free


def test_detector_and_features_bad_input():
    with pytest.raises(ValueError, match="k"):
        SelfSupervisedDetector(bank=4, k=9)
    with pytest.raises(ValueError, match="per_frame"):
        SelfSupervisedDetector(per_frame=True)
    with pytest.raises(ValueError, match="rgb"):
        pixel_features(torch.zeros(4, 4), torch.zeros(4, 4, 2), torch.ones(4, 4, dtype=torch.bool))
    with pytest.raises(ValueError, match="do not match"):
        pixel_features(torch.zeros(4, 4, 3), torch.zeros(4, 5, 2), torch.ones(4, 4, dtype=torch.bool))


def test_newton_logistic_matches_scikit_learn():
    g = torch.Generator().manual_seed(2)
    x = torch.randn(500, 3, generator=g, dtype=torch.float64)
    y = (
        x @ torch.tensor([1.5, -2.0, 0.5], dtype=torch.float64)
        + 0.3
        + torch.randn(500, generator=g, dtype=torch.float64)
        > 0
    ).double()
    design_x = torch.cat((torch.ones(500, 1, dtype=torch.float64), x), 1)
    w = newton_logistic(design_x, y, None, ridge=1e-3, steps=25)
    ref = LogisticRegression(C=1 / (1e-3 * 500), tol=1e-10, max_iter=1000).fit(x.numpy(), y.numpy())
    # sklearn minimises C sum(loss) + |w|^2 / 2; ours sum(loss) + ridge N |w|^2 / 2
    np.testing.assert_allclose(w[1:].numpy(), ref.coef_[0], rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(float(w[0]), ref.intercept_[0], rtol=1e-4, atol=1e-5)


def test_fusion_design_probability_and_round_trip(tmp_path):
    zone = torch.tensor([[0, 1], [2, -1]], dtype=torch.int8)
    src = {
        "memory": torch.tensor([[1.0, -2.0], [0.0, 0.0]]),
        "image": torch.ones(2, 2),
        "depth": torch.zeros(2, 2),
        "image_memory": torch.zeros(2, 2),
    }
    x, idx = design(src, zone)
    assert x.shape == (3, len(ZONES) * len(TERMS)) and idx.tolist() == [0, 1, 2]
    w = torch.zeros(len(ZONES), len(TERMS), dtype=torch.float64)
    w[:, 0] = torch.tensor([1.0, -1.0, 0.0], dtype=torch.float64)
    m = FusionModel(w)
    p = m.probability(src, zone)
    assert p[1, 1] == 0.0  # off the floor
    np.testing.assert_allclose(
        p.reshape(-1)[:3].numpy(), torch.sigmoid(torch.tensor([1.0, -1.0, 0.0])).numpy(), rtol=1e-6
    )
    m.save(tmp_path / "f.json")
    assert torch.equal(FusionModel.load(tmp_path / "f.json").weights, m.weights)
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(ValueError, match="not a fusion model"):
        FusionModel.load(tmp_path / "bad.json")
    old = (tmp_path / "f.json").read_text().replace('"beams"', '"band"')  # a file from before the rename
    (tmp_path / "old.json").write_text(old)
    with pytest.raises(ValueError, match="zone 'band' is called 'beams' now"):
        FusionModel.load(tmp_path / "old.json")
    with pytest.raises(ValueError, match="finite"):
        FusionModel(torch.full((len(ZONES), len(TERMS)), float("nan")))
    with pytest.raises(ValueError, match="missing"):
        design({"memory": src["memory"]}, zone)


def test_training_labels_drop_a_moved_objects_trail_in_the_blind_spot_only():
    from fusionnet.fsd.online import OnlineFreeSpace, training_labels

    mem = torch.tensor([[3.0, 3.0, 3.0, 3.0, -2.0, 0.0]])
    floor = torch.tensor([[True, True, True, True, True, False]])
    blind = torch.tensor([[True, True, False, False, True, True]])
    p = torch.tensor([[0.95, 0.5, 0.95, 0.5, 0.99, 0.1]])
    got = training_labels(mem, floor, blind, p, -0.5, 1.0, 0.9)
    # blind spot: the trail the detector is sure is floor gives no label, the unsure obstacle does;
    # in the beams every remembered obstacle is a label; free floor is free; off the floor nothing
    assert got.tolist() == [[-1, 0, 0, 0, 1, -1]]
    assert training_labels(mem, floor, blind, p, -0.5, 1.0, 1.0).tolist() == [[0, 0, 0, 0, 1, -1]]
    with pytest.raises(ValueError, match="label_confirm"):
        OnlineFreeSpace(0.6, 2.0, {"label_confirm": 0.0})


def _floor_scene(h=96, w=80, horizon=40, seed=3):
    """An image whose lower rows see a floor (a checker patch on a noisy grey floor)."""
    g = torch.Generator().manual_seed(seed)
    rgb = (torch.rand(h, w, 3, generator=g) * 60 + 90).to(torch.uint8)
    rgb[70:84, 20:40] = torch.tensor([40, 160, 40], dtype=torch.uint8)
    r = torch.arange(h, dtype=torch.float32)
    dist = torch.where(r >= horizon, 30.0 / (r - horizon + 1.0), torch.tensor(float("inf")))
    ang = torch.linspace(-1.0, 1.0, w)
    xy = torch.stack((dist[:, None] * ang.cos()[None], dist[:, None] * ang.sin()[None]), -1)
    floor = (r >= horizon)[:, None].expand(h, w).clone()
    return rgb, torch.where(floor[..., None], xy, torch.zeros_like(xy)), floor


def test_the_detectors_features_are_the_whole_images_on_the_floor():
    rgb, xy, floor = _floor_scene()
    whole = pixel_features(rgb, xy, floor)
    got = SelfSupervisedDetector().features(rgb, xy, floor)
    assert got.shape == whole.shape
    assert torch.equal(got[:, floor], whole[:, floor])  # bit for bit where the vote reads
    assert float(got[:, :10].abs().max()) == 0.0  # far above the floor: not computed
    none = torch.zeros_like(floor)
    assert torch.equal(SelfSupervisedDetector().features(rgb, xy, none), pixel_features(rgb, xy, none))


def test_refined_votes_equal_a_vote_on_every_pixel_where_coarse_votes_agree():
    from fusionnet.fsd.selfsup import refined_votes

    g = torch.Generator().manual_seed(4)
    feats = torch.zeros(2, 41, 57)
    feats[0, 10:25, 12:40] = 1.0  # a blob: the vote is piecewise constant with edges
    feats[1] = torch.rand(41, 57, generator=g)
    mask = torch.ones(41, 57, dtype=torch.bool)
    mask[:5] = False
    mask[30:, 50:] = False

    def vote(x):
        return torch.round(x[:, 0] * 4)  # constant per region of the first feature

    ref = torch.zeros(41, 57)
    ref[mask] = vote(feats[:, mask].T)
    calls = []
    got = refined_votes(lambda x: calls.append(len(x)) or vote(x), feats, mask)
    assert torch.equal(got, ref)  # a vote constant over regions larger than two pixels: exact
    assert sum(calls) < 0.6 * int(mask.sum())  # and about half the queries
    # a one-pixel detail between coarse pixels that agree is lost: the documented trade
    feats[0, 33, 21] = 1.0
    ref[33, 21] = 4.0
    assert float(refined_votes(vote, feats, mask)[33, 21]) == 0.0


def test_a_refined_detector_predicts_like_the_full_vote_on_a_scene():
    rgb, xy, floor = _floor_scene()
    labels = torch.full(floor.shape, -1, dtype=torch.int8)
    labels[floor] = 1
    labels[70:84, 20:40] = 0
    full, fine = (
        SelfSupervisedDetector(per_frame=800, bank=512, k=9),
        SelfSupervisedDetector(per_frame=800, bank=512, k=9, refine=True),
    )
    for det in (full, fine):
        f = det.features(rgb, xy, floor)
        det.learn(f, labels)
    a, b = full.predict(full.features(rgb, xy, floor), floor), fine.predict(fine.features(rgb, xy, floor), floor)
    assert float((a - b).abs().gt(1e-6).float().mean()) < 0.05
    assert float(b[76, 30]) < 0.2 and float(b[50, 60]) > 0.8
    with pytest.raises(ValueError, match="refine"):
        SelfSupervisedDetector(refine=1)
    for bad in (0, 1.5, True, "half"):
        with pytest.raises(ValueError, match="refine_budget"):
            SelfSupervisedDetector(refine_budget=bad)


def test_refined_votes_keep_the_coarse_vote_when_the_vote_varies_everywhere():
    from fusionnet.fsd.selfsup import refined_votes

    feats = torch.rand(1, 20, 30, generator=torch.Generator().manual_seed(5))  # no two pixels alike
    mask = torch.ones(20, 30, dtype=torch.bool)
    calls = []

    def vote(x):
        calls.append(len(x))
        return x[:, 0]

    got = refined_votes(vote, feats, mask, budget=0.5)
    assert calls == [150]  # the coarse lattice only
    coarse = feats[0, ::2, ::2].repeat_interleave(2, 0).repeat_interleave(2, 1)
    assert torch.equal(got, coarse)
    assert torch.equal(refined_votes(vote, feats, mask), feats[0])  # no budget: every pixel its own
    # an edge of the mask: a pixel whose coarse pixel is off the mask is voted itself, not given a 0
    edge = mask.clone()
    edge[4, 6] = False  # a coarse pixel
    calls.clear()
    got = refined_votes(vote, feats, edge, budget=0.5)
    assert calls == [149, 3]  # the coarse lattice, then the three pixels that coarse pixel stood for
    for r, c in ((4, 7), (5, 6), (5, 7)):
        assert float(got[r, c]) == float(feats[0, r, c])
    assert float(got[4, 6]) == 0.0 and float(got[5, 8]) == float(feats[0, 4, 8])
