"""A long, faulty stream through one :class:`fusionnet.Pipeline` (what a robot sends for hours):
scenes looped with the faults of docs/stream_faults.md injected at random (seeded), the resident
memory, the latency and the fused scores measured per block of frames.

:func:`faulty_stream` yields what a driver would send; :func:`soak` runs it and, beside it, the same
scenes once without faults (the clean reference), so the fused scores of fault-free frames can be
set against those of the same frames in a clean run. ``scripts/soak_pipeline.py`` is the command.
"""

from __future__ import annotations

import ctypes
import math
import os
import resource
import statistics
import time as clock
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from fusionnet.checks import check_number
from fusionnet.data.frame import Frame
from fusionnet.data.sweeps import Sweep
from fusionnet.metrics.masks import scores_from_counts

FAULTS = ("clock_reset", "repeat", "drop_sweeps", "late_sweep", "nan_pose", "jump", "blind", "no_sweep", "black",
          "saturated")  # fmt: skip
"""The faults injected (docs/stream_faults.md)."""

Scene = list[tuple[Frame, list[Sweep]]]


@dataclass
class Item:
    """One frame as the driver sends it: the frame, the LiDAR-only sweeps before it, the sweeps that
    arrive only after it (late), the fault injected (``""``: none) and where the frame came from."""

    frame: Frame
    before: list[Sweep]
    after: list[Sweep] = field(default_factory=list)
    fault: str = ""
    source: tuple[int, int] = (0, 0)
    repeat: bool = False


def _moved(pose: np.ndarray, shift: np.ndarray) -> np.ndarray:
    return shift @ pose


def faulty_stream(scenes: list[Scene], frames: int, seed: int = 0, p_fault: float = 0.1) -> Iterator[Item]:
    """``frames`` frames of the scenes in turn (looped), times continued across scenes (each scene
    starts where its own poses start: the pipeline sees a relocalisation there), each frame with
    probability ``p_fault`` given one fault of :data:`FAULTS` (seeded: the same stream every time)."""
    if not scenes or not all(scenes):
        raise ValueError("soak needs at least one scene with frames")
    rng = np.random.default_rng(seed)
    n, last = 0, 0.0
    while True:
        for si, scene in enumerate(scenes):
            first = min([scene[0][0].lidar_time, *(w.time for w in scene[0][1])])
            offset = last + 1.0 - first
            shift = np.eye(4)
            for fi, (f, history) in enumerate(scene):
                if n >= frames:
                    return
                fault = str(rng.choice(FAULTS)) if rng.random() < p_fault else ""
                if fault == "clock_reset":
                    offset -= 100.0
                if fault == "jump":
                    shift = shift.copy()
                    shift[:3, 3] += (5.0, 0.0, 0.0)
                t = f.lidar_time + offset
                before = [replace(w, time=w.time + offset, pose=_moved(w.pose, shift)) for w in history]
                frame = replace(f, lidar_time=t, camera_time=f.camera_time + offset, pose=_moved(f.pose, shift),
                                camera_pose=_moved(f.camera_pose, shift))  # fmt: skip
                after: list[Sweep] = []
                if fault == "drop_sweeps":
                    before = []
                elif fault == "late_sweep" and before:
                    before, after = before[:-1], before[-1:]
                elif fault == "nan_pose":
                    frame = replace(frame, pose=np.full((4, 4), np.nan))
                elif fault == "blind":
                    frame = replace(frame, points=torch.full_like(f.points, math.nan))
                elif fault == "no_sweep":
                    frame = replace(frame, points=f.points[:0])
                elif fault in ("black", "saturated"):
                    frame = replace(frame, rgb=np.full_like(f.rgb, 0 if fault == "black" else 255))
                yield Item(frame, before, after, fault, (si, fi))
                n += 1
                if fault == "repeat" and n < frames:
                    yield Item(frame, [], [], fault, (si, fi), repeat=True)
                    n += 1
                last = t


def rss_mb() -> float:
    """The process's resident memory now (MB; the peak where /proc is missing)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


class _MallInfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks",
                                               "uordblks", "fordblks", "keepcost")]  # fmt: skip


def heap_mb() -> float:
    """The C heap in use now (MB: glibc's ``mallinfo2``, allocated chunks plus mmapped blocks), NaN
    where the C library is not glibc >= 2.33. Unlike :func:`rss_mb` it leaves out the freed memory the
    allocator keeps for reuse, so a leak shows as growth here, where the resident memory also moves
    with the allocator's free lists."""
    try:
        libc = ctypes.CDLL("libc.so.6")
        fn = libc.mallinfo2
    except (OSError, AttributeError):
        return math.nan
    fn.restype = _MallInfo2
    m = fn()
    return (m.uordblks + m.hblkhd) / 2**20


def counts(free: torch.Tensor, frame: Frame) -> np.ndarray:
    """``[tp, fp, tn, fn, hazard pixels, of them called free]`` of a free mask against the frame's
    ground truth (hazard pixels: ``gt_instance > 0``, as the evaluation's ``false_free``)."""
    f, g = free.cpu().bool(), frame.gt_free.cpu().bool()
    tp, fp, fn = int((f & g).sum()), int((f & ~g).sum()), int((~f & g).sum())
    hazard = frame.gt_instance.cpu() > 0 if frame.gt_instance is not None else torch.zeros_like(g)
    return np.array([tp, fp, f.numel() - tp - fp - fn, fn, int(hazard.sum()), int((f & hazard).sum())])


def scores(c: np.ndarray) -> dict[str, float]:
    """Accuracy, F1 (:func:`~fusionnet.metrics.masks.scores_from_counts`) and ``false_free``, the
    share of hazard pixels called free, of pooled :func:`counts`."""
    s = scores_from_counts(*(int(v) for v in c[:4]))
    return {"accuracy": s["accuracy"], "f1": s["f1"], "false_free": c[5] / c[4] if c[4] else math.nan}


def clean_run(make_pipeline: Callable, scenes: list[Scene]) -> dict[tuple[int, int], torch.Tensor]:
    """The fused free mask of every frame of one fault-free pass over the scenes, by (scene, frame)."""
    pipe, out = make_pipeline(), {}
    for item in faulty_stream(scenes, sum(len(s) for s in scenes), p_fault=0.0):
        out[item.source] = pipe.run(item.frame, item.before).free
    return out


def soak(
    make_pipeline: Callable,
    scenes: list[Scene],
    frames: int = 3000,
    seed: int = 0,
    p_fault: float = 0.1,
    block: int = 500,
    report: Callable[[dict], None] | None = None,
) -> dict:
    """Run :func:`faulty_stream` through one pipeline; per ``block`` frames a row (RSS, the C heap in
    use, median / p99 ms, faults, resets, the fused scores of the fault-free frames with ground truth and those of the
    same frames in the clean run), passed to ``report`` as it is made. Returns the rows, the
    frames whose mask equals the clean run's (exactly) up to the first fault, the same count over
    the frames of scene passes without a fault since the scene's start (a relocalisation, after
    which the pipeline is a new one: they should all be equal) and the totals."""
    check_number("frames", frames, low=1, integer=True)
    check_number("block", block, low=1, integer=True)
    check_number("p_fault", p_fault, 0, 1)
    reference = clean_run(make_pipeline, scenes)
    pipe = make_pipeline()
    rows: list[dict] = []
    ms: list[float] = []
    faults = resets = 0
    c_soak, c_clean = np.zeros(6, np.int64), np.zeros(6, np.int64)
    identical, diverged = 0, False
    clean_pass, after_reset = False, [0, 0]  # [frames compared, equal] in fault-free scene passes
    start = rss_mb()
    for k, item in enumerate(faulty_stream(scenes, frames, seed, p_fault)):
        t0 = clock.perf_counter()
        out = pipe.run(item.frame, item.before)
        ms.append((clock.perf_counter() - t0) * 1e3)
        for w in item.after:
            pipe.add_sweep(w.points, w.time, w.pose)
        faults += bool(item.fault) and not item.repeat
        resets += bool(out.status.reset)
        diverged = diverged or bool(item.fault) or k >= len(reference)
        if not diverged:
            identical += bool(torch.equal(out.free, reference[item.source]))
        if item.source[1] == 0 and not item.repeat:
            clean_pass = not item.fault and "jumped" in out.status.reset
        clean_pass = clean_pass and not item.fault
        if clean_pass:
            after_reset[0] += 1
            after_reset[1] += bool(torch.equal(out.free, reference[item.source]))
        if not item.fault and item.frame.gt_free is not None and out.status.ok:
            c_soak += counts(out.free, item.frame)
            c_clean += counts(reference[item.source], item.frame)
        if (k + 1) % block == 0 or k + 1 == frames:
            lat = ms[-block:] if (k + 1) % block == 0 else ms[len(rows) * block :]
            row = {"frames": k + 1, "rss_mb": rss_mb(), "heap_mb": heap_mb(), "median_ms": statistics.median(lat),
                   "p99_ms": float(np.percentile(lat, 99)), "faults": faults, "resets": resets,
                   "soak": scores(c_soak), "clean": scores(c_clean)}  # fmt: skip
            rows.append(row)
            if report is not None:
                report(row)
            c_soak, c_clean = np.zeros(6, np.int64), np.zeros(6, np.int64)
    passes = {"frames": after_reset[0], "equal": after_reset[1]}
    return {"rows": rows, "rss_start_mb": start, "identical_before_first_fault": identical, "frames": frames,
            "seed": seed, "p_fault": p_fault, "fault_free_passes": passes}  # fmt: skip
