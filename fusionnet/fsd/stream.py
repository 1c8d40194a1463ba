"""What a robot's driver actually sends, and what the online step does with it (the stream-fault
contract of :class:`fusionnet.Pipeline`; the table in docs/stream_faults.md).

A driver repeats timestamps and sends them backwards (a clock reset), drops and delays sweeps, sends
an image with no sweep, a pose that jumps (relocalisation) or is NaN, a sweep with (almost) no
returns (a wet or covered sensor), a black or saturated image. :class:`StreamGuard` looks at each
input before the LiDAR memory or the image detector sees it and decides what may be used; every
frame's :class:`FrameStatus` says what was used and why. The rules:

* a frame earlier than the previous frame is a clock reset: both memories are emptied (the detector
  keeps what it learnt: the floor has not changed) and the frame starts a new drive;
* a frame at the previous frame's time repeats it: its sweep is not added a second time and the
  detector does not learn from it again;
* a sweep older than the newest one but inside the memory's window arrived late: it joins the
  memory at its own time (later frames use it); one older than the previous frame by more than the
  window, from before a relocalisation, or at the time of a sweep already kept is dropped;
* a pose that is not finite is not used: its sweep does not enter the memory, the memory sources
  are unknown (0) at that frame and the detector does not learn;
* a pose that leaves the constant-velocity prediction from the two poses before it by more than
  ``jump_distance`` (plus ``max_accel`` over the gap), or turns more than ``jump_angle`` beyond the
  turn rate before it, is a relocalisation: both memories are emptied and the image detector starts
  over (the robot may be on another floor), the pose starts a new drive;
* a sweep with fewer than ``min_returns`` finite returns (or none at all) is blind: it does not
  enter the memory, the depth source is unknown, the detector does not learn;
* an image that is mostly black, mostly saturated or flat is unusable: the image sources are
  unknown (``P(free)`` 0.5) and the detector does not learn from it;
* a dropped sweep needs no rule: the cells keep their older evidence, decayed, and their age grows.

Nothing here changes a clean stream: the evaluation runs the same step and its rows are those of
the step without the guard.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch

from fusionnet.checks import check_number, settings_of
from fusionnet.data.frame import Frame
from fusionnet.data.sweeps import Sweep


@dataclass(frozen=True)
class StreamSettings:
    """The guard's thresholds (``ogm.online.stream`` in ``configs/ogm/default.yaml``).

    Attributes:
        min_returns: a sweep with fewer finite returns is blind.
        jump_distance: metres a pose may leave the constant-velocity prediction (a relocalisation
            beyond it resets the memories).
        jump_angle: radians the rotation may leave the constant-rate prediction.
        max_accel: m/s^2 the platform may accelerate (widens the distance over long gaps).
        dark, bright: a grey level (0-255) at or below ``dark`` is black, at or above ``bright``
            saturated. unusable_fraction: the share of such pixels that makes an image unusable.
        min_contrast: grey-level standard deviation (0-255) below which an image is flat.
    """

    min_returns: int = 50
    jump_distance: float = 1.0
    jump_angle: float = 0.5
    max_accel: float = 10.0
    dark: int = 8
    bright: int = 247
    unusable_fraction: float = 0.9
    min_contrast: float = 2.0

    @classmethod
    def of(cls, settings: dict | StreamSettings | None) -> StreamSettings:
        """Settings from a dict of some of the fields (a YAML node); an unknown key is one line
        (:func:`~fusionnet.checks.settings_of`)."""
        return settings_of(cls, settings, "stream")

    def __post_init__(self):
        check_number("stream.min_returns", self.min_returns, low=1, integer=True)
        check_number("stream.jump_distance", self.jump_distance, low=0, above=True)
        check_number("stream.jump_angle", self.jump_angle, low=0, above=True)
        check_number("stream.max_accel", self.max_accel, low=0)
        check_number("stream.dark", self.dark, 0, 255)
        check_number("stream.bright", self.bright, 0, 255)
        if not self.dark < self.bright:
            raise ValueError(f"stream.dark ({self.dark}) must be below stream.bright ({self.bright})")
        check_number("stream.unusable_fraction", self.unusable_fraction, 0, 1, above=True)
        check_number("stream.min_contrast", self.min_contrast, low=0)


@dataclass(frozen=True)
class FrameStatus:
    """What one frame's output used, and why not where it did not.

    Attributes:
        sweep: ``used``, ``blind`` (fewer than ``min_returns`` finite returns), ``none`` (the frame
            came without a sweep) or ``repeated`` (the frame repeats the previous one's time).
        pose: ``used`` or ``invalid`` (not finite: the memory sources are unknown).
        image: ``used``, ``black``, ``saturated`` or ``flat`` (the image sources are unknown).
        learned: the image detector learnt from this frame.
        reset: why the memories were emptied before this frame (``""``: they were not).
        sweeps: LiDAR-only sweeps since the previous frame that entered the memory.
        dropped: those that did not, each with its reason.
    """

    sweep: str = "used"
    pose: str = "used"
    image: str = "used"
    learned: bool = True
    reset: str = ""
    sweeps: int = 0
    dropped: tuple[str, ...] = field(default=())

    @property
    def ok(self) -> bool:
        """Everything was used (a clean frame)."""
        return (self.sweep, self.pose, self.image, self.reset, self.dropped) == ("used", "used", "used", "", ())

    def summary(self) -> str:
        """One line: ``ok`` or what was not used and why."""
        if self.ok:
            return "ok"
        what = (("sweep", self.sweep), ("pose", self.pose), ("image", self.image))
        parts = [f"{k} {v}" for k, v in what if v != "used"]
        if self.reset:
            parts.insert(0, f"memory reset ({self.reset})")
        if not self.learned:
            parts.append("detector did not learn")
        if self.dropped:
            parts.append(f"{len(self.dropped)} sweep(s) dropped ({'; '.join(self.dropped)})")
        return ", ".join(parts)

    def as_dict(self) -> dict:
        return {"sweep": self.sweep, "pose": self.pose, "image": self.image, "learned": self.learned,
                "reset": self.reset, "sweeps": self.sweeps, "dropped": list(self.dropped)}  # fmt: skip


def without_origin(points: torch.Tensor) -> torch.Tensor:
    """A sweep without its returns at exactly (0, 0, 0) (some drivers' "no return"; as a point it
    stands ``h_l`` above the floor at the robot: an obstacle in its own cell)."""
    zero = (points == 0).all(-1)
    return points[~zero] if bool(zero.any()) else points


def finite_returns(points: torch.Tensor) -> int:
    """The sweep's returns with finite coordinates."""
    return int(torch.isfinite(points).all(1).sum()) if points.numel() else 0


def image_fault(rgb: np.ndarray, s: StreamSettings) -> str:
    """``""`` for a usable image, else ``black``, ``saturated`` or ``flat`` (module doc); judged on
    every 4th pixel each way (a fault covers the image, not a few pixels)."""
    sub = np.asarray(rgb)[::4, ::4]
    grey = sub.mean(2) if sub.ndim == 3 else sub.astype(np.float64)
    if float((grey <= s.dark).mean()) >= s.unusable_fraction:
        return "black"
    if float((grey >= s.bright).mean()) >= s.unusable_fraction:
        return "saturated"
    if float(grey.std()) < s.min_contrast:
        return "flat"
    return ""


def rotation_angle(r: np.ndarray) -> float:
    """The angle (rad) of a 3 x 3 rotation."""
    return float(math.acos(max(-1.0, min(1.0, (float(np.trace(r)) - 1.0) / 2.0))))


class StreamGuard:
    """The per-drive state of the rules (module doc): the times and poses seen so far."""

    def __init__(self, settings: StreamSettings | None = None):
        self.settings = settings or StreamSettings()
        self.poses: list[tuple[float, np.ndarray]] = []  # the last two accepted (time, pose)

    def restart(self) -> None:
        """A new drive (after a reset): no motion known."""
        self.poses = []

    def pose_fault(self, pose: np.ndarray) -> str:
        """``""`` or ``invalid`` (not a finite 4 x 4)."""
        p = np.asarray(pose, dtype=np.float64)
        return "" if p.shape == (4, 4) and bool(np.isfinite(p).all()) else "invalid"

    def jump(self, time: float, pose: np.ndarray) -> str:
        """Why ``pose`` at ``time`` is a relocalisation (``""``: it is not): how far it leaves the
        constant-velocity prediction from the two accepted poses before it."""
        if len(self.poses) < 2:
            return ""
        (t0, p0), (t1, p1) = self.poses
        dt, dt0 = time - t1, t1 - t0
        if dt <= 0 or dt0 <= 1e-6:
            return ""
        s = self.settings
        v = (p1[:3, 3] - p0[:3, 3]) / dt0
        miss = float(np.linalg.norm(pose[:3, 3] - (p1[:3, 3] + v * dt)))
        allowed = s.jump_distance + 0.5 * s.max_accel * dt * dt
        if miss > allowed:
            return f"pose jumped {miss:.2f} m from the predicted position in {dt:.3f} s"
        rate = rotation_angle(p0[:3, :3].T @ p1[:3, :3]) / dt0
        turn = rotation_angle(p1[:3, :3].T @ pose[:3, :3])
        if turn - rate * dt > s.jump_angle:  # more than the turn rate allows (turning less is no jump:
            # a rate from two poses a sweep apart carries the platform's vibration, large over a gap)
            return f"pose turned {math.degrees(turn):.0f} deg in {dt:.3f} s ({math.degrees(rate * dt):.0f} expected)"
        return ""

    def accept(self, time: float, pose: np.ndarray) -> None:
        """Remember an accepted pose (the motion the next one is checked against)."""
        if self.poses and time <= self.poses[-1][0] + 1e-6:
            return
        self.poses = [*self.poses, (float(time), np.asarray(pose, dtype=np.float64))][-2:]


# What the Pipeline is handed, checked (a wrong type or shape is a programming mistake: one error)


def checked_device(device) -> torch.device:
    """``device`` (a name such as ``"cpu"`` / ``"cuda:0"``, or a ``torch.device``) as a device this
    machine has, else one ValueError naming it."""
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError):
        raise ValueError(f"device must be a torch device such as 'cpu' or 'cuda:0', got {device!r:.60}") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {device!r}: CUDA is not available on this machine (use device='cpu')")
    if dev.type == "cuda" and dev.index is not None and dev.index >= torch.cuda.device_count():
        raise ValueError(f"device {device!r}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    return dev


def checked_frame(frame, sweeps) -> None:
    """A TypeError naming what :meth:`fusionnet.Pipeline.run` takes where ``frame`` is no Frame or ``sweeps``
    no list of Sweeps (an AttributeError deep inside before)."""
    if not isinstance(frame, Frame):
        raise TypeError(
            f"run takes a fusionnet.data.Frame, got {type(frame).__name__} (or call the pipeline: "
            "pipe(image, points, time, pose))"
        )
    if not isinstance(sweeps, list | tuple) or not all(isinstance(w, Sweep) for w in sweeps):
        raise TypeError(
            "sweeps must be a list of fusionnet.data.sweeps.Sweep (the LiDAR-only sweeps before the frame), "
            f"got {type(sweeps).__name__}"
        )


def checked_time(time, finite: bool = True) -> float:
    """A time in seconds as a float; not a number (None, a string, a bool), or not finite where
    ``finite``, is a ValueError."""
    ok = not isinstance(time, bool | str | bytes) and time is not None
    try:
        t = float(time) if ok else math.nan
    except (TypeError, ValueError):
        ok, t = False, math.nan
    if not ok or (finite and not math.isfinite(t)):
        raise ValueError(f"time must be a {'finite ' if finite else ''}number of seconds, got {time!r:.60}")
    return t


def checked_pose(pose) -> np.ndarray:
    """A 4 x 4 world-from-LiDAR pose as float64 (None: identity); another shape or a non-numeric
    array is a ValueError (NaN entries are a stream fault: docs/stream_faults.md)."""
    if pose is None:
        return np.eye(4)
    try:
        m = np.asarray(pose, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"pose must be a 4 x 4 matrix of numbers, got {pose!r:.60}") from None
    if m.shape != (4, 4):
        raise ValueError(f"pose must be a 4 x 4 matrix, got shape {m.shape}")
    return m


def checked_points(points) -> torch.Tensor:
    """A sweep's points as float (N, 3), None as no points; a wrong shape or type is a ValueError
    (returns at the origin are dropped where the frame or the sweep is used: ``without_origin``)."""
    if points is None:
        return torch.zeros(0, 3)
    pts = torch.as_tensor(points)
    if pts.ndim != 2 or pts.shape[-1] != 3 or not pts.is_floating_point():
        raise ValueError(f"points must be a float (N, 3) array, got {tuple(pts.shape)} {pts.dtype}")
    return pts.float()
