"""Confusion counts per (group, method, region), accumulated frame by frame, and the scores derived
from them."""

from __future__ import annotations

import math

import torch

from fusionnet.metrics.masks import scores_from_counts


def confusion_counts(pred: torch.Tensor, gt: torch.Tensor) -> tuple[int, int, int, int]:
    """``(tp, fp, tn, fn)`` of boolean prediction against boolean ground truth (any equal shapes):
    one pass, ``bincount`` of ``2 pred + gt``.

    Example:
        >>> confusion_counts(torch.tensor([True, True, False, False]), torch.tensor([True, False, False, True]))
        (1, 1, 1, 1)
    """
    p, g = (t.reshape(-1) if t.dtype == torch.bool else t.reshape(-1) != 0 for t in (pred, gt))
    c = torch.bincount(p.to(torch.uint8).mul_(2).add_(g.to(torch.uint8)).long(), minlength=4)
    tn, fn, fp, tp = (int(v) for v in c.tolist())
    return tp, fp, tn, fn


class ConfusionTable:
    """Confusion counts ``(tp, fp, tn, fn)`` per key (e.g. ``(scenario, method, region)``), updated
    frame by frame."""

    def __init__(self):
        self._counts: dict[tuple, list[int]] = {}
        self.owner: dict[str, str] = {}  # row name -> the method (config) that produced it

    def update(self, key: tuple, pred: torch.Tensor, gt: torch.Tensor) -> None:
        """Add a frame's (N,) or (H, W) boolean prediction against its ground truth."""
        if pred.shape != gt.shape:
            raise ValueError(f"{key}: prediction {tuple(pred.shape)} and ground truth {tuple(gt.shape)} differ")
        tot = self._counts.setdefault(key, [0, 0, 0, 0])
        if pred.numel():
            for i, v in enumerate(confusion_counts(pred, gt)):
                tot[i] += v

    def keys(self) -> list[tuple]:
        return list(self._counts)

    def counts(self, key: tuple) -> tuple[int, int, int, int]:
        """``(tp, fp, tn, fn)`` of one key."""
        tp, fp, tn, fn = self._counts[key]
        return tp, fp, tn, fn

    def scores(self, *keys: tuple) -> dict:
        """Scores of the pooled counts of ``keys``."""
        tot = [0, 0, 0, 0]
        for k in keys:
            tot = [a + b for a, b in zip(tot, self.counts(k), strict=True)]
        tp, fp, tn, fn = tot
        return scores_from_counts(tp, fp, tn, fn)


def hazard_counts(
    pred_free: torch.Tensor, instance: torch.Tensor, region: torch.Tensor, min_pixels: int = 10
) -> tuple[int, int]:
    """``(visible, detected)`` hazard instances of one frame in one region: an instance is visible
    with at least ``min_pixels`` pixels in the region, detected when the method calls at least half
    of those pixels not free.

    Example:
        >>> inst = torch.tensor([[1, 1, 2, 2], [0, 0, 2, 2]])
        >>> free = torch.tensor([[True, False, True, True], [True, True, True, False]])
        >>> hazard_counts(free, inst, torch.ones(2, 4, dtype=torch.bool), min_pixels=2)
        (2, 1)
    """
    inst = instance[region].reshape(-1).long()
    if inst.numel() == 0:
        return 0, 0
    n = int(inst.max()) + 1
    count = torch.bincount(inst, minlength=n)[1:]
    blocked = torch.bincount(inst, weights=(~pred_free[region].reshape(-1)).double(), minlength=n)[1:]
    visible = count >= min_pixels
    return int(visible.sum()), int((visible & (blocked >= 0.5 * count)).sum())


class FrameHazards:
    """One frame's hazard pixels in each region, gathered once: :meth:`counts` then gives
    :func:`hazard_counts` of any method's prediction from those pixels alone (a method and region
    costs a bincount over the hazards' pixels instead of two scans of the image).

    Args:
        instance: (H, W) hazard instance ids (0 = none).
        regions: name -> (H, W) bool region mask.
    """

    def __init__(self, instance: torch.Tensor, regions: dict[str, torch.Tensor], min_pixels: int = 10):
        inst = instance.reshape(-1).long()
        self.min_pixels = min_pixels
        self._regions: dict[str, tuple] = {}
        for name, reg in regions.items():
            if reg.shape != instance.shape:
                raise ValueError(f"region {name!r} {tuple(reg.shape)} and instances {tuple(instance.shape)} differ")
            idx = torch.nonzero(reg.reshape(-1) & (inst > 0)).squeeze(1)
            ids = inst[idx]
            n = int(ids.max()) + 1 if ids.numel() else 0
            self._regions[name] = (idx, ids, n, torch.bincount(ids, minlength=n)[1:])

    def counts(self, region: str, pred_free: torch.Tensor) -> tuple[int, int]:
        """``(visible, detected)`` of ``pred_free`` (H, W) in ``region``; see :func:`hazard_counts`."""
        idx, ids, n, count = self._regions[region]
        if n == 0:
            return 0, 0
        blocked = torch.bincount(ids, weights=(~pred_free.reshape(-1)[idx]).double(), minlength=n)[1:]
        visible = count >= self.min_pixels
        return int(visible.sum()), int((visible & (blocked >= 0.5 * count)).sum())

    def free_pixels(self, region: str, pred_free: torch.Tensor) -> tuple[int, int]:
        """``(hazard pixels, of them called free)`` of ``pred_free`` (H, W) in ``region`` (every
        hazard pixel, whatever its instance's size: the ``false_free`` safety figure)."""
        idx = self._regions[region][0]
        return int(idx.numel()), int(pred_free.reshape(-1)[idx].sum()) if idx.numel() else 0


class HazardTable:
    """Visible / detected hazard instances per key, summed over frames, and hazard pixels called free."""

    def __init__(self):
        self._n: dict[tuple, list[int]] = {}
        self._px: dict[tuple, list[int]] = {}

    def add_pixels(self, key: tuple, pixels: int, free: int) -> None:
        """Add one frame's hazard pixels and how many of them a method called free."""
        acc = self._px.setdefault(key, [0, 0])
        acc[0] += pixels
        acc[1] += free

    def update(self, key: tuple, pred_free, instance, region, min_pixels: int = 10) -> None:
        self.add(key, *hazard_counts(pred_free, instance, region, min_pixels))

    def add(self, key: tuple, visible: int, detected: int) -> None:
        """Add one frame's counts (e.g. from :meth:`FrameHazards.counts`)."""
        acc = self._n.setdefault(key, [0, 0])
        acc[0] += visible
        acc[1] += detected

    def scores(self, *keys: tuple) -> dict:
        """``hazards`` (visible instances, summed over frames), ``hazard_recall`` (NaN if none) and
        ``false_free``: the share of hazard pixels called free (NaN without hazard pixels)."""
        v = sum(self._n.get(k, [0, 0])[0] for k in keys)
        d = sum(self._n.get(k, [0, 0])[1] for k in keys)
        px = sum(self._px.get(k, [0, 0])[0] for k in keys)
        ff = sum(self._px.get(k, [0, 0])[1] for k in keys)
        return {"hazards": v, "hazard_recall": d / v if v else math.nan, "false_free": ff / px if px else math.nan}


class BinnedCurve:
    """A binned precision-recall curve (``steps`` evenly spaced thresholds in [0, 1], a pixel is
    called free at threshold ``t`` when ``p >= t``, as torchmetrics' ``BinaryPrecisionRecallCurve``
    with ``thresholds=steps``), kept as two histograms: an update is one ``bucketize`` and two
    ``bincount`` instead of a comparison against every threshold.

    Example:
        >>> c = BinnedCurve(3)
        >>> c.update(torch.tensor([0.2, 0.7, 0.9]), torch.tensor([False, True, True]))
        >>> c.best_f1()
        (1.0, 0.5)
    """

    def __init__(self, steps: int = 101):
        if steps < 2:
            raise ValueError(f"a curve needs at least 2 thresholds, got {steps}")
        self.thresholds = torch.linspace(0, 1, steps)
        self._pos = torch.zeros(steps + 1, dtype=torch.long)
        self._neg = torch.zeros(steps + 1, dtype=torch.long)

    def update(self, prob: torch.Tensor, gt: torch.Tensor) -> None:
        """Add (N,) or (H, W) probabilities and their boolean ground truth."""
        if prob.shape != gt.shape:
            raise ValueError(f"probabilities {tuple(prob.shape)} and ground truth {tuple(gt.shape)} differ")
        thr = self.thresholds.to(prob.device)
        idx = torch.bucketize(prob.reshape(-1).float().clamp(0, 1), thr, right=True)  # thresholds <= p
        g = gt.reshape(-1).bool()
        n = len(self._pos)
        self._pos += torch.bincount(idx[g], minlength=n).cpu()
        self._neg += torch.bincount(idx[~g], minlength=n).cpu()

    def best_f1(self) -> tuple[float, float]:
        """MaxF (KITTI road's): the best F1 over the thresholds, and that threshold (the lowest one
        on ties); 0 at every threshold without a true positive."""
        tp = self._pos.flip(0).cumsum(0).flip(0)[1:].double()  # pixels with p >= t_j
        fp = self._neg.flip(0).cumsum(0).flip(0)[1:].double()
        fn = float(self._pos.sum()) - tp
        den = 2 * tp + fp + fn
        f1 = torch.where(den > 0, 2 * tp / den.clamp_min(1), torch.zeros_like(tp))
        i = int(torch.argmax(f1))
        return float(f1[i]), float(self.thresholds[i])


class CurveTable:
    """Binned precision-recall curves (101 thresholds) of the rows that give a ``P(free)``, per key
    (e.g. ``(scenario, row)``), for MaxF beside the scores at 0.5."""

    def __init__(self, steps: int = 101):
        self.steps = steps
        self._curves: dict[tuple, BinnedCurve] = {}

    def update(self, key: tuple, prob: torch.Tensor, gt: torch.Tensor) -> None:
        if prob.shape != gt.shape:
            raise ValueError(f"{key}: probabilities {tuple(prob.shape)} and ground truth {tuple(gt.shape)} differ")
        if key not in self._curves:
            self._curves[key] = BinnedCurve(self.steps)
        self._curves[key].update(prob, gt)

    def max_f(self, key: tuple) -> dict:
        """``{"max_f", "max_f_threshold"}`` of a key, empty when it has no curve."""
        if key not in self._curves:
            return {}
        f, t = self._curves[key].best_f1()
        return {"max_f": f, "max_f_threshold": t}
