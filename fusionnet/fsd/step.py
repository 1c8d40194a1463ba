"""The one online step per frame: the sweeps since the previous frame into the LiDAR memory, the
online image detector's prediction and lesson, the depth rule, and the fused ``P(free)``.

:class:`OnlineStep` is the only per-frame loop body over the memory and the detector: the fusion
fit (:func:`fusionnet.train.fusion.fit_fusion`), the evaluation's online rows
(:mod:`fusionnet.eval.online_methods`) and :class:`fusionnet.Pipeline` all call it, with the sweeps
chosen by :func:`fusionnet.data.sweeps.sweeps_for_frame`, so what is fitted, what is measured and
what a robot runs are one computation.
"""

from __future__ import annotations

import math
import time as clock
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from fusionnet.data.sweeps import Sweep, sweeps_for_frame
from fusionnet.fsd.fusion_model import FusionModel, depth_logit
from fusionnet.fsd.online import OnlineFreeSpace, OnlineSources
from fusionnet.fsd.stream import FrameStatus, StreamGuard, StreamSettings, finite_returns, image_fault, without_origin
from fusionnet.threads import one_thread


@dataclass
class StepOutput:
    """One frame's online result.

    Attributes:
        sources: the memory, image and zone per pixel (:class:`~fusionnet.fsd.online.OnlineSources`);
            ``sources.status`` says what the frame used (:class:`~fusionnet.fsd.stream.FrameStatus`).
        fusion_sources: what the fusion sums (``memory``, ``image``, ``depth``, ``image_memory``).
        p_free: ``P(free)`` (H, W) per fusion model name (empty without models).
        ms: milliseconds of the stages ``memory``, ``image`` and ``fusion``.
    """

    sources: OnlineSources
    fusion_sources: dict[str, torch.Tensor]
    p_free: dict[str, torch.Tensor] = field(default_factory=dict)
    ms: dict[str, float] = field(default_factory=dict)


class OnlineStep:
    """The per-sequence online state and the per-frame step (module doc), with the stream-fault
    rules of :mod:`fusionnet.fsd.stream` applied to every sweep and frame before the memory or the
    detector sees it.

    Args:
        online: the memory + detector state (:class:`~fusionnet.fsd.online.OnlineFreeSpace`).
        tau: the depth rule's floor tolerance (m).
        models: fusion models by name (e.g. ``calibrated``, ``safe``); none for the fit.
        stream: the stream-fault thresholds (:class:`~fusionnet.fsd.stream.StreamSettings`).
    """

    def __init__(
        self,
        online: OnlineFreeSpace,
        tau: float = 0.05,
        models: dict[str, FusionModel] | None = None,
        stream: StreamSettings | None = None,
    ):
        if not tau > 0:
            raise ValueError(f"tau must be a positive tolerance in metres, got {tau!r}")
        self.online, self.tau = online, float(tau)
        self.models = dict(models or {})
        self.guard = StreamGuard(stream)
        self.frames = 0
        self._taken = 0
        self._dropped: list[str] = []
        self._reset = ""
        self._since = -math.inf

    @property
    def last_time(self) -> float:
        """The time of the last frame stepped (``-inf`` before the first)."""
        return self.online.last_time

    @property
    def stream(self) -> StreamSettings:
        return self.guard.settings

    def clear(self, why: str, at: float, relocated: bool = False) -> None:
        """Empty the memories and start a new drive at time ``at`` (a sweep from before it is
        dropped); after a relocalisation the image detector starts over too
        (:meth:`~fusionnet.fsd.online.OnlineFreeSpace.clear_memories`). The next frame's status
        says ``why``."""
        self._since = float(at)
        self.online.clear_memories(relocated)
        self.guard.restart()
        self._reset = why if not self._reset else f"{self._reset}; {why}"

    def _take(self, sweep: Sweep, check_jump: bool = True) -> str:
        """Add a sweep to the memory under the rules (module :mod:`~fusionnet.fsd.stream`); ``""``
        when it entered, else why not."""
        t = float(sweep.time)
        if not math.isfinite(t):
            return "time not finite"
        if self.guard.pose_fault(sweep.pose):
            return f"at {t:.3f} s: pose not finite"
        n = finite_returns(sweep.points)
        if n < self.stream.min_returns:
            return f"at {t:.3f} s: blind ({n} finite returns)"
        if t < self.online.last_time - self.online.memory.window - 1e-9:
            return f"at {t:.3f} s: late beyond the memory's window"
        if t < self._since:
            return f"at {t:.3f} s: from before the memory reset"
        points = without_origin(sweep.points)
        if t <= self.online.memory.newest:
            ok = self.online.memory.add_late(points, sweep.pose, t)
            return "" if ok else f"at {t:.3f} s: repeats a sweep's time"
        if check_jump:
            jump = self.guard.jump(t, np.asarray(sweep.pose, dtype=np.float64))
            if jump:
                self.clear(jump, t, relocated=True)
        self.online.memory.add(points, sweep.pose, t)
        self.guard.accept(t, sweep.pose)
        return ""

    def add_sweep(self, sweep: Sweep) -> bool:
        """Feed a LiDAR-only sweep into the memory as it arrives (a later frame does not pay for it);
        False when the rules kept it out (the next frame's status says why)."""
        with one_thread(sweep.points.device):
            why = self._take(sweep)
        if why:
            self._dropped.append(why)
        else:
            self._taken += 1
        return not why

    def advance(self, frame, sweeps: list[Sweep] | tuple = (), index: int | None = None) -> OnlineSources:
        """Step the memory and the detector through ``frame`` (a :class:`~fusionnet.data.frame.Frame`)
        with the sweeps since the previous frame (any list in time order: those before the previous
        frame and the frame's own are dropped, the frame's own sweep is added:
        :func:`~fusionnet.data.sweeps.sweeps_for_frame`). ``sources.status`` says what was used."""
        t = float(frame.lidar_time)
        if not math.isfinite(t):
            raise ValueError(f"{frame.name}: the frame's time must be a finite number of seconds, got {t!r}")
        last = self.online.last_time
        repeated = t == last
        if t < last:
            self.clear(f"time went back {last - t:.3f} s: clock reset", -math.inf)
        own = sweeps_for_frame(list(sweeps), self.online.last_time, frame, index)
        pose_bad = self.guard.pose_fault(frame.pose)
        n = finite_returns(frame.points)
        sweep = "none" if n == 0 else "blind" if n < self.stream.min_returns else "repeated" if repeated else "used"
        image = image_fault(frame.rgb, self.stream) or "used"
        with one_thread(frame.points.device):  # the same result on any number of threads
            for s in own[:-1]:
                self.add_sweep(replace(s, points=s.points.to(frame.points.device)))
            if not pose_bad and not repeated:
                jump = self.guard.jump(t, np.asarray(frame.pose, dtype=np.float64))
                if jump:
                    self.clear(jump, t, relocated=True)
                why = self._take(own[-1], check_jump=False) if sweep == "used" else ""
                if why:
                    self._dropped.append(f"the frame's own {why}")
                if sweep != "used":  # the pose is still the motion's latest
                    self.guard.accept(t, frame.pose)
            learn = sweep == "used" and not pose_bad and image == "used"
            src = self.online.step(frame, (), learn, image == "used", not pose_bad, remember=not repeated)
        src.status = FrameStatus(sweep, "invalid" if pose_bad else "used", image, learn, self._reset, self._taken,
                                 tuple(self._dropped))  # fmt: skip
        self._taken, self._dropped, self._reset = 0, [], ""
        self.frames += 1
        return src

    def fuse(self, src: OnlineSources, frame, depth, variance, noise_var, models=None, tau=None) -> StepOutput:
        """The fusion's sources and each model's ``P(free)`` from a frame's online sources and its
        densified depth (``depth``, ``variance`` or None, the densifier's ``noise_var``); ``models``
        and ``tau`` default to the step's own (a shared step serves rows with their own)."""
        t0 = clock.perf_counter()
        tau = self.tau if tau is None else float(tau)
        dl = depth_logit(depth, variance, noise_var, frame.camera, frame.h_c, tau, frame.extrinsics)
        if src.status.sweep in ("none", "blind"):  # no depth from a sweep that was not there
            dl = torch.zeros_like(dl)
        sources = src.fusion_sources(dl)
        p = {name: m.probability(sources, src.zone) for name, m in (self.models if models is None else models).items()}
        ms = {"memory": src.ms_memory, "image": src.ms_image, "fusion": (clock.perf_counter() - t0) * 1e3}
        return StepOutput(src, sources, p, ms)

    def __call__(self, frame, sweeps, depth, variance, noise_var, index: int | None = None) -> StepOutput:
        """:meth:`advance` then :meth:`fuse`: one frame, start to end."""
        return self.fuse(self.advance(frame, sweeps, index), frame, depth, variance, noise_var)
