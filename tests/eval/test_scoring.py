import pytest
import torch

from fusionnet.eval.scoring import ConfusionTable, FrameHazards, hazard_counts


@pytest.mark.parametrize("min_pixels", [0, 1, 10])
def test_frame_hazards_equal_hazard_counts(min_pixels):
    """The per-frame precomputation gives hazard_counts' answer for every region and prediction
    (regions without hazards, an empty region, instances outside a region, min_pixels 0)."""
    g = torch.Generator().manual_seed(1)
    inst = torch.zeros(40, 60, dtype=torch.uint8)
    for k, (r, c, h, w) in enumerate([(2, 3, 8, 9), (20, 30, 3, 4), (30, 5, 6, 20), (10, 50, 2, 2)], start=1):
        inst[r : r + h, c : c + w] = k
    regions = {
        "all": torch.ones(40, 60, dtype=torch.bool),
        "left": torch.zeros(40, 60, dtype=torch.bool).index_fill_(1, torch.arange(25), True),
        "none": torch.zeros(40, 60, dtype=torch.bool),
        "no_hazard": torch.zeros(40, 60, dtype=torch.bool).index_fill_(0, torch.tensor([39]), True),
        "random": torch.rand(40, 60, generator=g) < 0.5,
    }
    fh = FrameHazards(inst, regions, min_pixels)
    seen = 0
    for _ in range(5):
        pred = torch.rand(40, 60, generator=g) < torch.rand((), generator=g)
        for name, reg in regions.items():
            ref = hazard_counts(pred, inst, reg, min_pixels)
            assert fh.counts(name, pred) == ref
            seen += ref[0]
    assert seen > 0
    with pytest.raises(ValueError, match="differ"):
        FrameHazards(inst, {"bad": torch.ones(4, 4, dtype=torch.bool)})


def test_confusion_table_counts_booleans():
    g = torch.Generator().manual_seed(2)
    pred, gt = torch.rand(500, generator=g) < 0.4, torch.rand(500, generator=g) < 0.6
    t = ConfusionTable()
    t.update(("a",), pred, gt)
    tp, fp, tn, fn = t.counts(("a",))
    assert (tp, fp, tn, fn) == (
        int((pred & gt).sum()),
        int((pred & ~gt).sum()),
        int((~pred & ~gt).sum()),
        int((~pred & gt).sum()),
    )
    from sklearn.metrics import confusion_matrix  # an independent reference, pooled over two frames

    pred2, gt2 = torch.rand(7, 9, generator=g) < 0.5, torch.rand(7, 9, generator=g) < 0.5
    t.update(("a",), pred2, gt2)
    t.update(("b",), pred2[:0], gt2[:0])  # an empty frame: a key with zero counts
    (ref_tn, ref_fp), (ref_fn, ref_tp) = confusion_matrix(
        torch.cat((gt, gt2.reshape(-1))).numpy(), torch.cat((pred, pred2.reshape(-1))).numpy(), labels=[False, True]
    )
    assert t.counts(("a",)) == (ref_tp, ref_fp, ref_tn, ref_fn) and t.counts(("b",)) == (0, 0, 0, 0)
    with pytest.raises(ValueError, match="differ"):
        t.update(("a",), pred2, gt2.T)


def test_false_free_counts_hazard_pixels_called_free():
    import torch

    from fusionnet.eval.scoring import FrameHazards, HazardTable

    inst = torch.tensor([[1, 1, 0], [2, 0, 0]])
    region = {"image": torch.ones(2, 3, dtype=torch.bool), "left": torch.tensor([[1, 0, 0], [1, 0, 0]]).bool()}
    pred = torch.tensor([[True, False, True], [True, True, True]])
    fh = FrameHazards(inst, region, min_pixels=1)
    assert fh.free_pixels("image", pred) == (3, 2)
    assert fh.free_pixels("left", pred) == (2, 2)
    t = HazardTable()
    t.add_pixels(("a",), *fh.free_pixels("image", pred))
    assert t.scores(("a",))["false_free"] == 2 / 3
    assert t.scores(("b",))["false_free"] != t.scores(("b",))["false_free"]  # NaN without hazard pixels


def test_curve_table_max_f_matches_a_threshold_sweep():
    import torch

    from fusionnet.eval.scoring import CurveTable

    g = torch.Generator().manual_seed(0)
    gt = torch.rand(40, 40, generator=g) > 0.4
    p = (gt.float() * 0.5 + torch.rand(40, 40, generator=g) * 0.5).clamp(0, 1)
    t = CurveTable()
    t.update(("all", "x"), p[:20], gt[:20])
    t.update(("all", "x"), p[20:], gt[20:])
    got = t.max_f(("all", "x"))
    best = 0.0
    for th in torch.linspace(0, 1, 101):
        pred = p >= th
        tp, fp, fn = (pred & gt).sum(), (pred & ~gt).sum(), (~pred & gt).sum()
        best = max(best, float(2 * tp / (2 * tp + fp + fn)))
    assert abs(got["max_f"] - best) < 1e-6 and t.max_f(("all", "none")) == {}


def test_binned_curve_matches_torchmetrics_precision_recall_curve():
    import torch
    from torchmetrics.classification import BinaryPrecisionRecallCurve

    from fusionnet.eval.scoring import BinnedCurve

    g = torch.Generator().manual_seed(3)
    for steps in (2, 11, 101):
        ref, got = BinaryPrecisionRecallCurve(thresholds=steps), BinnedCurve(steps)
        for _ in range(3):
            gt = torch.rand(500, generator=g) > 0.3
            p = (gt.float() * 0.3 + torch.rand(500, generator=g) * 0.7).clamp(0, 1)
            p[:20] = torch.linspace(0, 1, steps)[torch.randint(0, steps, (20,), generator=g)]  # on thresholds
            ref.update(p, gt.long())
            got.update(p, gt)
        precision, recall, thr = ref.compute()
        pr, rc = precision[: len(thr)].double(), recall[: len(thr)].double()
        f1 = torch.where(pr + rc > 0, 2 * pr * rc / (pr + rc), torch.zeros_like(pr))
        f, t = got.best_f1()
        assert abs(f - float(f1.max())) < 1e-6
        assert t == float(thr[int(torch.argmax(f1))])
    empty = BinnedCurve(5)
    empty.update(torch.tensor([0.3]), torch.tensor([False]))
    assert empty.best_f1() == (0.0, 0.0)
    with pytest.raises(ValueError, match="differ"):
        empty.update(torch.zeros(3), torch.zeros(4, dtype=torch.bool))
