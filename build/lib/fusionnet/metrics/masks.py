"""Pixel-level free-space metrics against a ground-truth mask (SPEC §4)."""

from __future__ import annotations

import math

import torch


def mask_metrics(pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor | None = None) -> dict[str, float]:
    """Accuracy, precision, TPR (recall), F1 and IoU of a boolean prediction.

    ``accuracy = 1 - |pred xor gt| / pixels``, ``precision = TP / (TP + FP)``,
    ``tpr = TP / (TP + FN)``; undefined ratios (no positive prediction / no positive pixel) are NaN.

    Args:
        pred, gt: boolean tensors of one shape (any batch layout).
        valid: optional mask of pixels to score.

    Example:
        >>> m = mask_metrics(torch.tensor([1, 1, 0, 0]).bool(), torch.tensor([1, 0, 1, 0]).bool())
        >>> m["accuracy"], m["precision"], m["tpr"]
        (0.5, 0.5, 0.5)
    """
    if pred.shape != gt.shape:
        raise ValueError(f"pred {tuple(pred.shape)} and gt {tuple(gt.shape)} differ in shape")
    p, g = pred.bool(), gt.bool()
    if valid is not None:
        if valid.shape != gt.shape:
            raise ValueError(f"valid {tuple(valid.shape)} does not match gt {tuple(gt.shape)}")
        p, g = p[valid.bool()], g[valid.bool()]
    n = p.numel()
    tp = int((p & g).sum())
    fp = int((p & ~g).sum())
    fn = int((~p & g).sum())

    def ratio(a, b):
        return a / b if b else math.nan

    prec, tpr = ratio(tp, tp + fp), ratio(tp, tp + fn)
    return {
        "accuracy": ratio(n - fp - fn, n),
        "precision": prec,
        "tpr": tpr,
        "f1": ratio(2 * tp, 2 * tp + fp + fn),
        "iou": ratio(tp, tp + fp + fn),
        "n_pixels": n,
    }
