"""Fitting a GP densifier honestly on the *input* of a ring hold-out: type-II maximum likelihood on
the kept rings' pixels, and the split *inside* the kept rings (half of them predict the other half)
on which ``scripts/fit_gp.py`` calibrates the variance. The held-out (scored) rings reach neither."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from fusionnet.densify.gp_densifier import GPDensifier


def fit_on_inputs(
    gp: GPDensifier, greys: list[torch.Tensor], sparses: list[torch.Tensor], iters=120, max_patches=400, seed=0
) -> list[float]:
    """ML-II of ``gp``'s kernel and noise on the patches of several (1, 1, H, W) input maps (any
    sizes: patches of all frames are pooled). Returns the loss history."""
    xs, ys, ls = [], [], []
    g = torch.Generator().manual_seed(seed)
    for grey, sparse in zip(greys, sparses, strict=True):
        pb, mt, _ = gp._gather(grey.double(), sparse.double())
        keep = torch.nonzero(pb.lengths > 0).squeeze(1)
        keep = keep[torch.randperm(keep.numel(), generator=g)[:max_patches]]
        nmax = int(pb.lengths[keep].max())
        xs.append(pb.x_train[keep, :nmax])
        ys.append(pb.y_train[keep, :nmax] - mt[keep, :nmax])
        ls.append(pb.lengths[keep])
    if not xs:
        raise ValueError("no input frame to fit on")
    n = max(x.shape[1] for x in xs)
    x = torch.cat([F.pad(v, (0, 0, 0, n - v.shape[1])) for v in xs])
    y = torch.cat([F.pad(v, (0, n - v.shape[1])) for v in ys])
    return gp.fit_points(x, y, torch.cat(ls), iters=iters)


def split_rings(ring: torch.Tensor, keep_every: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Masks (N,) of the calibration split *within* the input rings ``ring % keep_every == 0``:
    every other input ring predicts the ones in between."""
    inp = (ring % keep_every) == 0
    k = torch.div(ring, keep_every, rounding_mode="floor")
    return inp & (k % 2 == 0), inp & (k % 2 == 1)


__all__ = ["fit_on_inputs", "split_rings"]
