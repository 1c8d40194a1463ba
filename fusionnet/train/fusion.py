"""Fitting the probabilistic fusion (:mod:`fusionnet.fsd.fusion_model`) on training renderings.

The online pipeline (:class:`fusionnet.fsd.online.OnlineFreeSpace`: memory and self-supervised
detector, which never read ground truth) runs causally over every sequence of a training rendering;
per frame a sample of floor pixels gives its sources and the ground-truth free label; a logistic
regression per zone fits the weights. The result is cached as JSON under a key of everything it
depends on (the online settings, the rendering, the depth densifier, the code version), so later
evaluations load it.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import torch

import fusionnet
from fusionnet.fsd.fusion_model import TERMS, ZONES, FusionModel, design
from fusionnet.fsd.online import OnlineFreeSpace
from fusionnet.fsd.step import OnlineStep
from fusionnet.progress import track
from fusionnet.threads import one_thread

HAZARD_WEIGHTS = (1.0, 3.0, 10.0, 30.0, 100.0)


def design_rows(frames: list, sweeps: list, online: OnlineFreeSpace, depth_of: Callable, tau: float) -> Iterator:
    """``(frame, design rows, flat pixel indices)`` per frame of one sequence, in order: the frames
    stepped through :class:`~fusionnet.fsd.step.OnlineStep` (the pipeline's step) with ``sweeps``
    (the sequence's, time order), each frame's fusion sources made design rows
    (:func:`~fusionnet.fsd.fusion_model.design`). Frames need ground truth (the fit's labels)."""
    step = OnlineStep(online, tau)
    for f in frames:
        if f.gt_free is None:
            raise ValueError(f"{f.name}: fitting the fusion needs ground truth")
        out = step(f, sweeps, *depth_of(f))
        x, idx = design(out.fusion_sources, out.sources.zone)
        yield f, x, idx


def fit_fusion(
    sequences: list[tuple[list, list]],
    make_online: Callable[[float], OnlineFreeSpace],
    depth_of: Callable,
    tau: float,
    per_frame: int = 20000,
    seed: int = 0,
    hazard_weights: tuple[float, ...] = HAZARD_WEIGHTS,
    max_false_free: float = 0.05,
) -> tuple[dict[str, FusionModel], int]:
    """Fit the fusion on ``sequences`` (``(frames, sweeps)`` each, frames with ground truth).

    Args:
        make_online: ``h_l -> OnlineFreeSpace`` (a fresh state per sequence).
        depth_of: ``frame -> (depth, variance | None, noise_var)``, the depth source.
        tau: the floor tolerance of the depth rule (m).
        per_frame: floor pixels sampled per frame.
        hazard_weights, max_false_free: the safety operating point (model ``safe``). A missed hazard
            costs more than a false obstacle: hazard pixels (ground-truth instances) weigh ``lambda``
            in the fit; of each ``lambda``'s fit and each decision shift (:data:`SHIFTS`), the one
            of highest training accuracy that calls at most ``max_false_free`` of the training
            hazard pixels free (:func:`_fit_models`).

    Returns ``{"calibrated": unweighted fit (a calibrated P(free)), "safe": the weighted one}`` and
    the number of pixels they were fitted on.
    """
    gen = torch.Generator().manual_seed(seed)
    xs, ys, hs, ws = [], [], [], []
    rest = torch.zeros(3, dtype=torch.float64)  # off-floor pixels: all, not free (right), hazard
    for k, (frames, sweeps) in enumerate(sequences, 1):
        if not frames:
            continue
        rows = design_rows(frames, sweeps, make_online(frames[0].h_l), depth_of, tau)
        for f, x, idx in track(rows, f"fusion fit, sequence {k}/{len(sequences)}", total=len(frames)):
            take = torch.randperm(idx.numel(), generator=gen)[:per_frame]
            xs.append(x[take])
            ys.append(f.gt_free.reshape(-1)[idx[take]].double())
            inst = f.gt_instance if f.gt_instance is not None else torch.zeros_like(f.gt_free, dtype=torch.long)
            hs.append(inst.reshape(-1)[idx[take]] > 0)
            ws.append(torch.full((take.numel(),), idx.numel() / max(take.numel(), 1), dtype=torch.float64))
            off = torch.ones(f.gt_free.numel(), dtype=torch.bool)
            off[idx] = False  # the pipeline calls every off-floor pixel not free
            rest += torch.tensor([float(off.sum()), float((off & (f.gt_free.reshape(-1) <= 0.5)).sum()),
                                  float((off & (inst.reshape(-1) > 0)).sum())], dtype=torch.float64)  # fmt: skip
    if not xs:
        raise ValueError("no training frames to fit the fusion on")
    x, y, haz, w = torch.cat(xs), torch.cat(ys), torch.cat(hs), torch.cat(ws)
    with one_thread(x.device):  # threaded reductions would move the weights' last bits with the load
        return _fit_models(x, y, haz, hazard_weights, max_false_free, (w, rest)), int(len(y))


SHIFTS = tuple(float(v) for v in torch.linspace(-2.0, 4.0, 25))
"""Decision shifts (logit units) the safe operating point is chosen among: ``P(free) > 0.5`` of the
shifted model is ``P(free) > sigmoid(shift)`` of the fitted one."""


def _fit_models(x, y, haz, hazard_weights, max_false_free, scored=None) -> dict[str, FusionModel]:
    """The calibrated fit and the safe operating point (see :func:`fit_fusion`): among the fits of
    each hazard weight and each decision shift of :data:`SHIFTS` (a shift moves every zone's bias),
    the one of highest training accuracy that calls at most ``max_false_free`` of the training hazard
    pixels free (the most cautious one if none does).

    ``scored``: ``(w, rest)`` to score the candidates the way the evaluation scores a frame: each
    sampled row stands for ``w`` floor pixels, and ``rest`` = (pixels off the floor, of them not
    free, of them hazard) adds the pixels the pipeline calls not free without a row. None: the rows
    alone, one pixel each."""
    calibrated = FusionModel.fit(x, y)
    calibrated.info = {"hazard_weight": 1.0}
    truth = y > 0.5
    w, rest = scored if scored is not None else (torch.ones_like(y), torch.zeros(3, dtype=torch.float64))
    w = w.double()
    n_all, n_haz = float(w.sum() + rest[0]), float(w[haz].sum() + rest[2])
    best, best_key, tried = None, None, []
    bias = [k * len(TERMS) + TERMS.index("bias") for k in range(len(ZONES))]
    for lam in hazard_weights:
        model = calibrated if lam == 1.0 else FusionModel.fit(x, y, torch.where(haz, float(lam), 1.0).double())
        z = x.double() @ model.weights.reshape(-1)
        for shift in SHIFTS:
            free = z > shift
            ff = float(w[free & haz].sum()) / n_haz if n_haz > 0 else 0.0
            acc = (float(w[free == truth].sum()) + float(rest[1])) / n_all
            info = {"hazard_weight": lam, "shift": shift, "train_false_free": ff, "train_accuracy": acc}
            tried.append([lam, round(shift, 4), round(ff, 5), round(acc, 5)])
            key = (ff <= max_false_free, acc if ff <= max_false_free else -ff)
            if best_key is None or key > best_key:
                best, best_key = (model, info), key
    assert best is not None
    model, info = best
    w = model.weights.reshape(-1).clone()
    w[bias] -= info["shift"]
    safe = FusionModel(w.reshape(len(ZONES), -1))
    safe.info = {**info, "tried_columns": ["hazard_weight", "shift", "train_false_free", "train_accuracy"],
                 "tried": tried}  # fmt: skip
    return {"calibrated": calibrated, "safe": safe}


def fusion_key(parts: dict) -> str:
    """A hash of what the fitted fusion depends on (plus the code version)."""
    blob = json.dumps({"version": fusionnet.__version__, **parts}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


FUSION_NAMES = ("calibrated", "safe")


def shipped_fusion_models(folder: str | Path, key: str) -> dict[str, FusionModel] | None:
    """The fusion models ``folder/fusion_[<prefix>]<name>.json`` (the package's :data:`SHIPPED`;
    a prefix such as ``fast_`` marks another preset's) fitted under ``key`` (their ``fit.key``), by
    name, when every name of :data:`FUSION_NAMES` has one; else None."""
    found: dict[str, FusionModel] = {}
    for p in sorted(Path(folder).glob("fusion_*.json")):
        name = next((n for n in FUSION_NAMES if p.stem.endswith(n)), None)
        m = FusionModel.load(p)
        if name is not None and m.info.get("key") == key:
            found[name] = m
    return found if set(found) == set(FUSION_NAMES) else None


def load_or_fit_fusion(
    cache_dir: str | Path,
    parts: dict,
    fit: Callable[[], tuple[dict, int]],
    log=print,
    shipped: str | Path | None = None,
):
    """The fusion models (name -> :class:`FusionModel`) cached under ``cache_dir/fusion-<key>/``, or
    the ones in ``shipped`` (the package's weights) when they were fitted under the same key, else
    fitted by ``fit()`` (written into a temporary folder renamed into place)."""
    key = fusion_key(parts)
    folder = Path(cache_dir) / f"fusion-{key}"
    if folder.is_dir():
        models = {p.stem: FusionModel.load(p) for p in sorted(folder.glob("*.json"))}
        log(f"fusion weights reused from {folder}")
        return models
    if shipped is not None and (models := shipped_fusion_models(shipped, key)) is not None:
        log(f"fusion weights: the package's, fitted with these settings on the same training rendering ({shipped})")
        return models
    t0 = time.perf_counter()
    models, n = fit()
    for m in models.values():
        m.info = {**m.info, "key": key}
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = folder.with_name(f".{folder.name}.tmp{os.getpid()}")
    tmp.mkdir(parents=True, exist_ok=True)
    for name, m in models.items():
        m.save(tmp / f"{name}.json")
    os.replace(tmp, folder)
    for name, m in models.items():
        log(f"fusion ({name}) fitted on {n} training pixels ({time.perf_counter() - t0:.0f} s): {m.describe()}")
    return models
