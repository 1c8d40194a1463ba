"""One call per frame: an image, its LiDAR sweep and the rig's calibration in, dense depth with its
variance, the LiDAR memory, the online image detector and the fused free-space probability out.

:class:`Pipeline` holds what a robot keeps between frames (the LiDAR memory and the image detector
that the LiDAR teaches), so frames must come in time order; :meth:`Pipeline.reset` starts a new
drive. The steps are the evaluation's (``fusion:probabilistic``): align (project the sweep),
densify (the GP), the online sources (memory + self-supervised detector), the depth rule with the
GP's variance, and the per-pixel logistic fusion with weights fitted on the built-in scenarios'
training rendering (shipped in ``fusionnet/fsd/weights/``; refit them with
``scripts/export_weights.py``).

Example:
    >>> import numpy as np, torch
    >>> from fusionnet.geometry import EquirectangularCamera, Extrinsics
    >>> pipe = Pipeline(EquirectangularCamera(128, 64), Extrinsics(torch.eye(4)), h_l=0.6)
    >>> ring = torch.linspace(0, 6.28, 400)
    >>> floor = torch.stack((3 * ring.cos(), 3 * ring.sin(), torch.full_like(ring, -0.6)), -1)
    >>> out = pipe(np.full((64, 128, 3), 128, np.uint8), floor, time=0.0)
    >>> out.p_free.shape, sorted(out.ms)
    (torch.Size([64, 128]), ['align', 'densify', 'fusion', 'image', 'memory', 'total'])
"""

from __future__ import annotations

import functools
import math
import time as clock
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import numpy as np
import torch

from fusionnet.checks import check_flag, check_number, settings_of, updated
from fusionnet.config import online_defaults
from fusionnet.data.frame import Frame
from fusionnet.data.sequence import Sequence
from fusionnet.data.sweeps import Sweep
from fusionnet.densify import GaussianLikelihood, GPDensifier, SpatialGreyKernel
from fusionnet.densify.contract import checked_output, noise_variance
from fusionnet.fsd import stream
from fusionnet.fsd.fusion_model import FusionModel, shipped_fusion
from fusionnet.fsd.online import OnlineFreeSpace, OnlineSettings
from fusionnet.fsd.step import OnlineStep
from fusionnet.fsd.stream import FrameStatus, finite_returns, without_origin
from fusionnet.geometry.camera import CameraModel
from fusionnet.geometry.extrinsics import Extrinsics
from fusionnet.geometry.lidar import VLP16, LidarModel
from fusionnet.ogm.memory import MemoryGrid


def default_densifier(max_points: int | None = None) -> GPDensifier:
    """The GP of ``configs/densifier/gp.yaml`` (spatial x grey kernel); ``max_points=128``:
    ``configs/densifier/gp_fast.yaml``."""
    kernel = SpatialGreyKernel(k_p=22.4, k_i=0.00144, outputscale=3.06)
    return GPDensifier(kernel, likelihood=GaussianLikelihood(0.06, 0.03), patch_size=16, context=8,
                       chunk_size=128, max_points=max_points)  # fmt: skip


PRESETS = ("full", "fast")
"""The pipeline's settings: ``full`` (the evaluation's ``fusion:probabilistic``) and ``fast`` (the GP
on at most 128 returns per window, ``densifier=gp_fast``, and the k-NN vote coarse to fine,
``ogm.online.selfsup.refine=true``, with fusion weights fitted for them on the training rendering).
Their cost and scores: docs/benchmarks.md."""


def preset(name: str, fusion: str = "calibrated") -> dict:
    """The :class:`Pipeline` keyword arguments of a preset (:data:`PRESETS`) with its shipped
    fusion weights (``calibrated`` or ``safe``): ``Pipeline(camera, extrinsics, h_l, **preset("fast"))``."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; known: {list(PRESETS)}")
    if name == "full":
        return {"fusion": shipped_fusion(fusion)}
    return {"densifier": default_densifier(max_points=128), "online": {"selfsup": {"refine": True}},
            "fusion": shipped_fusion(fusion, prefix="fast_")}  # fmt: skip


@dataclass
class PipelineOutput:
    """One frame's results, all (H, W) on the pipeline's device.

    Attributes:
        sparse: LiDAR depth projected into the camera (0 = no return).
        depth, variance: the densifier's depth and posterior variance (None without one); NaN / inf
            above :meth:`Pipeline.depth_start` unless the pipeline was built with ``depth_rows="all"``.
        memory: the LiDAR memory's occupancy log-odds at each pixel's floor cell.
        p_image: the online image detector's P(free) (0.5 before it has learnt anything).
        p_free: the fused P(free); ``free`` = ``p_free > threshold``.
        zone: 0 blind spot, 1 beams (up to 10 m), 2 farther, -1 not floor (the ray misses the floor).
        grid: the memory grid (X, Y) around the robot at this frame.
        ms: milliseconds per stage (align, densify, memory, image, fusion) and the frame's wall time
            (``total``; with ``overlap`` memory and image run beside densify, so the stages sum to more).
        fusion_sources: the per-pixel sources the fusion summed (``memory``, ``image``, ``depth``,
            ``image_memory``: :data:`fusionnet.fsd.fusion_model.SOURCES`).
        status: what the frame used, and why not where it did not
            (:class:`~fusionnet.fsd.stream.FrameStatus`; ``status.ok`` on a clean stream).
    """

    sparse: torch.Tensor
    depth: torch.Tensor
    variance: torch.Tensor | None
    memory: torch.Tensor
    p_image: torch.Tensor
    p_free: torch.Tensor
    free: torch.Tensor
    zone: torch.Tensor
    grid: MemoryGrid
    ms: dict[str, float]
    fusion_sources: dict[str, torch.Tensor]
    status: FrameStatus


@dataclass(frozen=True)
class PipelineSettings:
    """How a :class:`Pipeline` decides and computes, checked when built (also given to the Pipeline
    as single keywords: ``Pipeline(camera, extrinsics, h_l, depth_rows="all")``).

    Attributes:
        tau: the depth rule's floor tolerance (m; the evaluation's ``fusion`` rule).
        threshold: the decision probability: ``free = p_free > threshold``, in (0, 1).
        depth_rows: ``floor`` densifies only the rows from the first patch row whose rays meet the
            floor (:meth:`Pipeline.depth_start`; depth is NaN and variance inf above: the fusion
            reads depth on floor pixels only, and the horizon's upper half costs as much as the
            rest); ``all`` densifies the whole image.
        overlap: run the memory and the image detector on a thread of their own while the densifier
            runs (each computation is deterministic on its own, so the result is the same as in
            sequence). Off by default: on two cores the GP and the k-NN vote each keep both busy,
            so it saved nothing (docs/benchmarks.md); it pays when the densifier runs on a GPU.
    """

    tau: float = 0.05
    threshold: float = 0.5
    depth_rows: str = "floor"
    overlap: bool = False

    def __post_init__(self):
        object.__setattr__(self, "tau", float(check_number("tau", self.tau, 0.0, above=True)))
        t = float(check_number("threshold", self.threshold, 0.0, above=True))
        if t >= 1.0:
            raise ValueError(f"threshold must lie in (0, 1), got {self.threshold!r}")
        object.__setattr__(self, "threshold", t)
        if self.depth_rows not in ("floor", "all"):
            raise ValueError(f"depth_rows must be 'floor' or 'all', got {self.depth_rows!r}")
        check_flag("overlap", self.overlap)

    @classmethod
    def of(cls, settings: PipelineSettings | Mapping | None) -> PipelineSettings:
        """From a mapping of some fields (the others their defaults), an instance or None."""
        return settings_of(cls, settings, "pipeline")


class Pipeline:
    """Free space per frame for one camera + LiDAR rig (module doc).

    Args:
        camera, extrinsics: the camera model and the LiDAR -> camera transform.
        h_l: LiDAR height above the floor (m). h_c: camera height (default: h_l plus the camera
            centre's height in the LiDAR frame).
        lidar: the LiDAR model (its lowest beam sets the blind spot); default VLP-16 at ``h_l``.
        densifier: ``forward(grey, sparse) -> (depth, variance | None)``; default the GP.
        fusion: a :class:`FusionModel` or a shipped name (``calibrated``, ``safe``).
        online: the memory + image detector state: an :class:`OnlineFreeSpace` of your own, an
            :class:`~fusionnet.fsd.online.OnlineSettings`, or overrides of the evaluation's settings
            (keys of ``ogm.online``, e.g. ``{"selfsup": {"stride": 4}}``; kept by :meth:`reset`);
            default the evaluation's settings on a 0.1 m, 20 m grid.
        settings: a :class:`PipelineSettings` (or a mapping of its fields; None: the defaults).
        device: where the tensors live (``cpu`` or ``cuda``).
        fields: single fields of :class:`PipelineSettings` over ``settings`` (``tau``,
            ``threshold``, ``depth_rows``, ``overlap``).
    """

    def __init__(
        self,
        camera: CameraModel,
        extrinsics: Extrinsics,
        h_l: float,
        h_c: float | None = None,
        lidar: LidarModel | None = None,
        densifier=None,
        fusion: FusionModel | str = "calibrated",
        online: OnlineFreeSpace | OnlineSettings | Mapping | None = None,
        settings: PipelineSettings | Mapping | None = None,
        device: str | torch.device = "cpu",
        **fields,
    ):
        if "online_settings" in fields:
            raise TypeError("Pipeline(online_settings=...) is Pipeline(online=...) now (settings or overrides)")
        s = self.settings = updated(PipelineSettings.of(settings), fields)
        self.tau, self.threshold, self.depth_rows, self.overlap = s.tau, s.threshold, s.depth_rows, s.overlap
        if not isinstance(camera, CameraModel) or not isinstance(extrinsics, Extrinsics):
            raise TypeError("camera must be a CameraModel and extrinsics an Extrinsics")
        # heights in metres above the floor; None, a string or a bool is one clear error
        h_l = float(check_number("h_l", h_l, 0, above=True))
        self.camera, self.extrinsics, self.h_l = camera, extrinsics, h_l
        h_c = h_l + float(extrinsics.camera_centre[2]) if h_c is None else h_c
        self.h_c = float(check_number("h_c", h_c, 0, above=True))
        if lidar is not None and not isinstance(lidar, LidarModel):
            raise TypeError(f"lidar must be a LidarModel (e.g. fusionnet.geometry.lidar.VLP16), got {lidar!r:.60}")
        self.lidar = replace(lidar or VLP16, mount_height=self.h_l)
        self.device = stream.checked_device(device)
        if densifier is not None and not isinstance(densifier, torch.nn.Module):
            raise TypeError(
                "densifier must be a densifier module (a torch.nn.Module called as module(grey, sparse), e.g. "
                f"fusionnet.densify.GPDensifier), got {type(densifier).__name__}"
            )
        self.densifier = (densifier if densifier is not None else default_densifier()).to(self.device)
        if not isinstance(fusion, str | FusionModel):
            raise TypeError(f"fusion must be 'calibrated', 'safe' or a FusionModel, got {type(fusion).__name__}")
        self.fusion = shipped_fusion(fusion) if isinstance(fusion, str) else fusion
        if online is not None and not isinstance(online, OnlineFreeSpace | OnlineSettings | Mapping):
            raise TypeError(
                "online must be an OnlineFreeSpace, an OnlineSettings or a mapping of overrides, "
                f"got {type(online).__name__}"
            )
        self._online = online if isinstance(online, OnlineFreeSpace) else None
        if isinstance(online, OnlineFreeSpace):
            self.online_settings = online.settings
        elif isinstance(online, OnlineSettings):
            self.online_settings = online
        else:
            self.online_settings = OnlineSettings.of(online_defaults()).merged(online)
        self.step = self._new_step(self._online)

    @classmethod
    def for_sequence(cls, seq: Sequence, h_l: float | None = None, h_c: float | None = None, **kwargs) -> Pipeline:
        """A pipeline for a sequence folder's rig: its first frame's camera and extrinsics, the
        manifest's rig heights unless ``h_l`` / ``h_c`` are given; other arguments as the constructor."""
        rig_l, rig_c = seq.rig_heights()
        h_l = rig_l if h_l is None else h_l
        h_c = rig_c if h_c is None else h_c
        if h_l is None:
            raise ValueError(f"{seq.root}: the manifest has no rig heights; give the LiDAR height (--h-l <m>)")
        return cls(seq.camera_of(0), seq.extrinsics_of(0), h_l, h_c, **kwargs)

    def _default_online(self) -> OnlineFreeSpace:
        """The online state of :attr:`online_settings` (the evaluation's, ``ogm.online`` of
        ``configs/ogm/default.yaml``, with the constructor's overrides)."""
        return OnlineFreeSpace(self.h_l, self.lidar.blind_spot_range(), self.online_settings)

    def reset(self) -> None:
        """Forget the memory and what the image detector learnt (a new drive)."""
        if self._online is not None:
            raise RuntimeError("reset() rebuilds the default online state; build a new Pipeline for a custom one")
        self.step = self._new_step(None)

    def _new_step(self, online: OnlineFreeSpace | None) -> OnlineStep:
        return OnlineStep(online or self._default_online(), self.tau, {"fusion": self.fusion},
                          self.online_settings.stream)  # fmt: skip

    def add_sweep(self, points: torch.Tensor | np.ndarray, time: float, pose: np.ndarray | None = None) -> float:
        """Feed a LiDAR-only sweep (one without an image) into the memory as it arrives, so the
        frame that follows does not pay for it; returns the milliseconds it took. A sweep the
        stream rules keep out (late beyond the memory's window, a pose or time that is not finite,
        blind: docs/stream_faults.md) is dropped, and the next frame's ``status`` lists it."""
        pts = stream.checked_points(points)
        t0 = clock.perf_counter()
        sweep = Sweep(stream.checked_time(time, finite=False), stream.checked_pose(pose), pts.to(self.device))
        self.step.add_sweep(sweep)  # a NaN time or pose is a stream fault (dropped), a wrong type an error
        return (clock.perf_counter() - t0) * 1e3

    @property
    def online(self) -> OnlineFreeSpace:
        """The memory + image detector state."""
        return self.step.online

    @property
    def frames(self) -> int:
        """Frames stepped since the start (or the last :meth:`reset`)."""
        return self.step.frames

    def __call__(
        self,
        image: np.ndarray,
        points: torch.Tensor | np.ndarray,
        time: float | None = None,
        pose: np.ndarray | None = None,
        sweeps: list[Sweep] | tuple = (),
    ) -> PipelineOutput:
        """One frame: ``image`` (H, W, 3) uint8 RGB, ``points`` (N, 3) in the LiDAR frame (None: the
        image came without a sweep; returns at the origin, a driver's "no return", are dropped), its
        ``time`` (s; default 0.1 s after the previous frame) and ``pose`` (4 x 4 world-from-LiDAR;
        default identity: a robot that does not move; NaN: unknown), with the LiDAR-only ``sweeps``
        since the previous frame (optional, in time order). Faults of the stream (time going back,
        a pose jump, a blind sweep, a black image, ...) are handled as docs/stream_faults.md says and
        reported in the output's ``status``."""
        pts = stream.checked_points(points)
        img = np.asarray(image)
        if img.shape != (self.camera.height, self.camera.width, 3) or img.dtype != np.uint8:
            raise ValueError(
                f"image must be ({self.camera.height}, {self.camera.width}, 3) uint8 RGB (the camera's size), "
                f"got {img.shape} {img.dtype}"
            )
        t = (0.0 if self.frames == 0 else self.online.last_time + 0.1) if time is None else stream.checked_time(time)
        pose = stream.checked_pose(pose)
        frame = Frame(pts.float().to(self.device), img, self.camera, self.extrinsics, pose=pose, camera_pose=pose,
                      lidar_time=t, camera_time=t, h_l=self.h_l, h_c=self.h_c, name=f"frame{self.frames}")  # fmt: skip
        return self.run(frame, sweeps)

    def depth_start(self, frame: Frame) -> int:
        """The first image row the densifier is asked for: 0 with ``depth_rows="all"``; with
        ``"floor"`` the first row of the densifier's patch grid (``patch_size``, default 16) that holds
        a pixel whose ray meets the floor inside the grid (the fusion reads depth nowhere else)."""
        if self.depth_rows == "all":
            return 0
        cells = self.online.cells(frame.camera, frame.extrinsics, self.device)
        rows = torch.nonzero(cells.floor.any(1))
        if rows.numel() == 0:
            return 0
        p = int(getattr(self.densifier, "patch_size", 16))
        return (int(rows[0]) // p) * p

    def _densify(self, frame: Frame, grey: torch.Tensor, sparse: torch.Tensor):
        """Depth and variance (H, W) on the rows from :meth:`depth_start` (NaN and None above): the
        densifier sees one more patch row above them, so those rows' patches keep their context."""
        k = self.depth_start(frame)
        c = max(0, k - int(getattr(self.densifier, "patch_size", 16)))
        with torch.inference_mode():
            d, v = checked_output(self.densifier, self.densifier(grey[None, None, c:], sparse[None, None, c:]),
                                  sparse[None, None, c:])  # fmt: skip
        if c == 0 and k == 0:
            return d[0, 0], None if v is None else v[0, 0]
        depth = torch.full(grey.shape, math.nan, dtype=d.dtype, device=d.device)
        depth[k:] = d[0, 0, k - c :]
        if v is None:
            return depth, None
        var = torch.full(grey.shape, math.inf, dtype=v.dtype, device=v.device)
        var[k:] = v[0, 0, k - c :]
        return depth, var

    def advance(self, frame: Frame, sweeps: list[Sweep] | tuple = ()) -> None:
        """Step the memory and the image detector through ``frame`` without densifying or fusing (a
        resumed run replays the frames it wrote before, so the state it continues from is the same)."""
        stream.checked_frame(frame, sweeps)
        if (frame.h_l, frame.h_c) != (self.h_l, self.h_c):
            frame = replace(frame, h_l=self.h_l, h_c=self.h_c)
        self.step.advance(frame, sweeps)

    def run(self, frame: Frame, sweeps: list[Sweep] | tuple = ()) -> PipelineOutput:
        """One :class:`~fusionnet.data.frame.Frame` (its ``pose`` and ``lidar_time`` are used) with the
        LiDAR-only sweeps since the previous frame; the frame's own sweep is added here."""
        stream.checked_frame(frame, sweeps)
        if (frame.camera.width, frame.camera.height) != (self.camera.width, self.camera.height):
            raise ValueError(
                f"{frame.name}: camera {frame.camera.width}x{frame.camera.height}, the pipeline's is "
                f"{self.camera.width}x{self.camera.height} (one pipeline per camera)"
            )
        if (frame.h_l, frame.h_c) != (self.h_l, self.h_c):  # the rig's heights are the pipeline's
            frame = replace(frame, h_l=self.h_l, h_c=self.h_c)
        kept = without_origin(frame.points)  # a driver's "no return" is no point for the depth either
        if kept.shape[0] != frame.points.shape[0]:
            frame = replace(frame, points=kept)
        t0 = clock.perf_counter()
        sparse = frame.sparse.to(self.device)
        grey = frame.grey.to(self.device)
        self.depth_start(frame)  # the pixel -> floor cell map is built here, before the two tasks share it
        t1 = clock.perf_counter()
        densify = self._densify
        if finite_returns(frame.points) < self.step.stream.min_returns:  # a blind sweep: no depth
            densify = _no_depth
        if self.overlap:  # the memory and the detector on their own thread while the densifier runs
            task = _worker().submit(self.step.advance, frame, sweeps)
            depth, var = densify(frame, grey, sparse)
            t2 = clock.perf_counter()
            src = task.result()
        else:
            depth, var = densify(frame, grey, sparse)
            t2 = clock.perf_counter()
            src = self.step.advance(frame, sweeps)
        out = self.step.fuse(src, frame, depth, var, noise_variance(self.densifier))
        t3 = clock.perf_counter()
        p = out.p_free["fusion"]
        ms = {"align": (t1 - t0) * 1e3, "densify": (t2 - t1) * 1e3, **out.ms}
        ms["total"] = (t3 - t0) * 1e3
        return PipelineOutput(
            sparse,
            depth,
            var,
            src.memory,
            src.p_image,
            p,
            p > self.threshold,
            src.zone,
            src.grid,
            ms,
            out.fusion_sources,
            src.status,
        )


def _no_depth(frame: Frame, grey: torch.Tensor, sparse: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """What a blind sweep gives: no depth anywhere (NaN, variance inf)."""
    return torch.full_like(grey, math.nan), torch.full_like(grey, math.inf)


@functools.lru_cache(maxsize=1)
def _worker() -> ThreadPoolExecutor:
    """The thread the pipelines' online steps run on beside the densifier (one for the process)."""
    return ThreadPoolExecutor(1, thread_name_prefix="fusionnet-online")
