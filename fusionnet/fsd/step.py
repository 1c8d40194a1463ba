"""The one online step per frame: the sweeps since the previous frame into the LiDAR memory, the
online image detector's prediction and lesson, the depth rule, and the fused ``P(free)``.

:class:`OnlineStep` is the only per-frame loop body over the memory and the detector: the fusion
fit (:func:`fusionnet.train.fusion.fit_fusion`), the evaluation's online rows
(:mod:`fusionnet.eval.online_methods`) and :class:`fusionnet.Pipeline` all call it, with the sweeps
chosen by :func:`fusionnet.data.sweeps.sweeps_for_frame`, so what is fitted, what is measured and
what a robot runs are one computation.
"""

from __future__ import annotations

import time as clock
from dataclasses import dataclass, field

import torch

from fusionnet.data.sweeps import Sweep, sweeps_for_frame
from fusionnet.fsd.fusion_model import FusionModel, depth_logit
from fusionnet.fsd.online import OnlineFreeSpace, OnlineSources
from fusionnet.threads import one_thread


@dataclass
class StepOutput:
    """One frame's online result.

    Attributes:
        sources: the memory, image and zone per pixel (:class:`~fusionnet.fsd.online.OnlineSources`).
        fusion_sources: what the fusion sums (``memory``, ``image``, ``depth``, ``image_memory``).
        p_free: ``P(free)`` (H, W) per fusion model name (empty without models).
        ms: milliseconds of the stages ``memory``, ``image`` and ``fusion``.
    """

    sources: OnlineSources
    fusion_sources: dict[str, torch.Tensor]
    p_free: dict[str, torch.Tensor] = field(default_factory=dict)
    ms: dict[str, float] = field(default_factory=dict)


class OnlineStep:
    """The per-sequence online state and the per-frame step (module doc).

    Args:
        online: the memory + detector state (:class:`~fusionnet.fsd.online.OnlineFreeSpace`).
        tau: the depth rule's floor tolerance (m).
        models: fusion models by name (e.g. ``calibrated``, ``safe``); none for the fit.
    """

    def __init__(self, online: OnlineFreeSpace, tau: float = 0.05, models: dict[str, FusionModel] | None = None):
        if not tau > 0:
            raise ValueError(f"tau must be a positive tolerance in metres, got {tau!r}")
        self.online, self.tau = online, float(tau)
        self.models = dict(models or {})
        self.frames = 0

    @property
    def last_time(self) -> float:
        """The time of the last frame stepped (``-inf`` before the first)."""
        return self.online.last_time

    def add_sweep(self, sweep: Sweep) -> None:
        """Feed a LiDAR-only sweep into the memory as it arrives (a later frame does not pay for it)."""
        if sweep.time < self.online.last_time:
            raise ValueError(f"sweeps must come in time order after the last frame, got time {sweep.time!r}")
        with one_thread(sweep.points.device):
            self.online.memory.add(sweep.points, sweep.pose, float(sweep.time))

    def advance(self, frame, sweeps: list[Sweep] | tuple = (), index: int | None = None) -> OnlineSources:
        """Step the memory and the detector through ``frame`` (a :class:`~fusionnet.data.frame.Frame`)
        with the sweeps since the previous frame (any list in time order: those before the previous
        frame and the frame's own are dropped, the frame's own sweep is added:
        :func:`~fusionnet.data.sweeps.sweeps_for_frame`)."""
        own = sweeps_for_frame(list(sweeps), self.online.last_time, frame, index)
        with one_thread(frame.points.device):  # the same result on any number of threads
            src = self.online.step(frame, own)
        self.frames += 1
        return src

    def fuse(self, src: OnlineSources, frame, depth, variance, noise_var, models=None, tau=None) -> StepOutput:
        """The fusion's sources and each model's ``P(free)`` from a frame's online sources and its
        densified depth (``depth``, ``variance`` or None, the densifier's ``noise_var``); ``models``
        and ``tau`` default to the step's own (a shared step serves rows with their own)."""
        t0 = clock.perf_counter()
        tau = self.tau if tau is None else float(tau)
        sources = src.fusion_sources(depth_logit(depth, variance, noise_var, frame.camera, frame.h_c, tau))
        p = {name: m.probability(sources, src.zone) for name, m in (self.models if models is None else models).items()}
        ms = {"memory": src.ms_memory, "image": src.ms_image, "fusion": (clock.perf_counter() - t0) * 1e3}
        return StepOutput(src, sources, p, ms)

    def __call__(self, frame, sweeps, depth, variance, noise_var, index: int | None = None) -> StepOutput:
        """:meth:`advance` then :meth:`fuse`: one frame, start to end."""
        return self.fuse(self.advance(frame, sweeps, index), frame, depth, variance, noise_var)
