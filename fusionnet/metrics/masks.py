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
    tp = int((p & g).sum())
    fp = int((p & ~g).sum())
    fn = int((~p & g).sum())
    return scores_from_counts(tp, fp, p.numel() - tp - fp - fn, fn)


def scores_from_counts(tp: int, fp: int, tn: int, fn: int) -> dict:
    """Accuracy, precision, TPR, F1, IoU (NaN where undefined) and the pixel count of confusion counts.

    Example:
        >>> s = scores_from_counts(tp=1, fp=1, tn=1, fn=1)
        >>> s["accuracy"], s["precision"], s["tpr"], s["n_pixels"]
        (0.5, 0.5, 0.5, 4)
    """
    n = tp + fp + fn + tn

    def ratio(a, b):
        return a / b if b else math.nan

    return {
        "accuracy": ratio(tp + tn, n),
        "precision": ratio(tp, tp + fp),
        "tpr": ratio(tp, tp + fn),
        "f1": ratio(2 * tp, 2 * tp + fp + fn),
        "iou": ratio(tp, tp + fp + fn),
        "n_pixels": n,
    }
