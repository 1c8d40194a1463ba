import math

import pytest
import torch
from torchmetrics.functional.classification import (
    binary_accuracy,
    binary_f1_score,
    binary_jaccard_index,
    binary_precision,
    binary_recall,
)

from fusionnet.metrics import mask_metrics


def test_hand_computed():
    pred = torch.tensor([[1, 1, 1, 0], [0, 0, 1, 0]]).bool()
    gt = torch.tensor([[1, 0, 1, 1], [0, 0, 0, 1]]).bool()
    # TP = 2, FP = 2, FN = 2, TN = 2
    m = mask_metrics(pred, gt)
    assert m == {"accuracy": 0.5, "precision": 0.5, "tpr": 0.5, "f1": 0.5, "iou": 2 / 6, "n_pixels": 8}


def test_against_torchmetrics():
    g = torch.Generator().manual_seed(0)
    pred = torch.rand(4, 30, 40, generator=g) > 0.4
    gt = torch.rand(4, 30, 40, generator=g) > 0.5
    m = mask_metrics(pred, gt)
    p, t = pred.flatten().long(), gt.flatten().long()
    assert m["accuracy"] == pytest.approx(float(binary_accuracy(p, t)))
    assert m["precision"] == pytest.approx(float(binary_precision(p, t)))
    assert m["tpr"] == pytest.approx(float(binary_recall(p, t)))
    assert m["f1"] == pytest.approx(float(binary_f1_score(p, t)))
    assert m["iou"] == pytest.approx(float(binary_jaccard_index(p, t)))


def test_edge_cases_and_errors():
    m = mask_metrics(torch.zeros(5, dtype=torch.bool), torch.zeros(5, dtype=torch.bool))
    assert m["accuracy"] == 1.0 and math.isnan(m["precision"]) and math.isnan(m["tpr"])
    valid = torch.tensor([True, False, True, False])
    m = mask_metrics(torch.tensor([1, 1, 0, 0]).bool(), torch.tensor([1, 0, 0, 1]).bool(), valid)
    assert m["n_pixels"] == 2 and m["accuracy"] == 1.0
    with pytest.raises(ValueError, match="differ in shape"):
        mask_metrics(torch.zeros(3, dtype=torch.bool), torch.zeros(4, dtype=torch.bool))
