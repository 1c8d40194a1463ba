"""LiDAR-only sweeps of a sequence between its frames (the history a LiDAR memory needs).

A robot keeps every sweep; a sequence stores a camera image only at its frames. A sequence folder
may hold the other sweeps in ``sweeps/``::

    sweeps/manifest.json   {"format": "fusionnet-sweeps", "sweeps": [{"time", "pose", "lidar"}, ...]}
    sweeps/000000.npz      the sweep, as lidar/*.npz

:func:`sequence_sweeps` lists every sweep of a sequence in time order, the frames' own included,
so a reader without ``sweeps/`` (an imported recording: every sweep is a frame) gives its frames'.
The built-in scenarios render theirs with :func:`render_history` (written atomically).
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from fusionnet.data.frame import Frame
from fusionnet.data.readers.cloud import json_matrix, read_json
from fusionnet.data.sequence import Sequence, _lidar_from_npz, remove_stale
from fusionnet.data.sim.scenarios import get_scenario
from fusionnet.data.sim.simulator import Rig, Simulator

FORMAT = "fusionnet-sweeps"


@dataclass
class Sweep:
    """One sweep: its time (s), 4x4 world-from-LiDAR pose, points (N, 3) in its own LiDAR frame,
    and the frame index it belongs to (None for a LiDAR-only sweep)."""

    time: float
    pose: np.ndarray
    points: torch.Tensor
    frame: int | None = None


def sweeps_for_frame(sweeps: list[Sweep], after: float, frame, index: int | None = None) -> list[Sweep]:
    """The sweeps a frame brings to the LiDAR memory: those of ``sweeps`` (time order) after
    ``after`` (the previous frame's time) and before the frame, then the frame's own sweep (its
    ``points`` at its ``lidar_time`` and ``pose``). A sweep in ``sweeps`` at the frame's own time is
    the frame's (a sequence's list holds them, :func:`sequence_sweeps`) and is not added twice. This
    is the one rule the fusion fit, the evaluation and :class:`fusionnet.Pipeline` use.

    Example:
        >>> from types import SimpleNamespace
        >>> f = SimpleNamespace(lidar_time=0.3, pose=np.eye(4), points=torch.zeros(1, 3))
        >>> ws = [Sweep(t, np.eye(4), torch.zeros(1, 3)) for t in (0.1, 0.2, 0.3, 0.4)]
        >>> [w.time for w in sweeps_for_frame(ws, 0.1, f)]
        [0.2, 0.3]
    """
    t = float(frame.lidar_time)
    history = [s for s in sweeps if after < s.time < t - 1e-9]
    return [*history, Sweep(t, frame.pose, frame.points, index)]


def sequence_sweeps(seq: Sequence, with_frames: bool = True) -> list[Sweep]:
    """Every LiDAR-only sweep of ``seq`` (``sweeps/``) and, with ``with_frames``, the frames' own
    sweeps (points loaded lazily per frame would cost an image read: they are loaded here), sorted
    by time. A malformed ``sweeps/manifest.json`` is a ValueError naming the file."""
    out: list[Sweep] = []
    mpath = seq.root / "sweeps" / "manifest.json"
    if mpath.is_file():
        m = read_json(mpath, "sweeps manifest")
        if not isinstance(m, dict) or m.get("format") != FORMAT or not isinstance(m.get("sweeps"), list):
            raise ValueError(f"{mpath}: not a {FORMAT} manifest (needs 'format' and a 'sweeps' list)")
        for k, e in enumerate(m["sweeps"]):
            where = f"{mpath}: sweeps[{k}]"
            if not isinstance(e, dict) or not {"time", "pose", "lidar"} <= set(e):
                raise ValueError(f"{where}: needs 'time', 'pose' and 'lidar'")
            t = e["time"]
            if isinstance(t, bool) or not isinstance(t, int | float) or not np.isfinite(t):
                raise ValueError(f"{where}.time must be a number of seconds, got {t!r:.80}")
            pose = json_matrix(e["pose"], (4, 4), f"{where}.pose")
            pts, _ = _lidar_from_npz(mpath.parent / str(e["lidar"]))
            out.append(Sweep(float(t), np.asarray(pose, dtype=np.float64), pts))
    if with_frames:
        for i, f in enumerate(seq.manifest["frames"]):
            pts, _ = _lidar_from_npz(seq.root / f["lidar"])
            out.append(Sweep(float(f.get("lidar_time", 0.0)), np.asarray(f["pose"], dtype=np.float64), pts, i))
    return sorted(out, key=lambda s: (s.time, s.frame is not None))


def sequence_stream(seq: Sequence, frames: int | None = None) -> Iterator[tuple[int, Frame, list[Sweep]]]:
    """``(index, frame, sweeps)`` for the first ``frames`` frames of a sequence folder (all when
    None) in order, each with the LiDAR-only sweeps (``sweeps/``) since the previous frame: what
    :meth:`Pipeline.run` takes."""
    sweeps = [s for s in sequence_sweeps(seq) if s.frame is None]  # in time order
    n = len(seq) if frames is None else min(len(seq), int(frames))
    k = 0
    for i in range(n):
        f = seq.load(i)
        start = k
        while k < len(sweeps) and sweeps[k].time <= f.lidar_time + 1e-9:
            k += 1
        yield i, f, sweeps[start:k]


def render_history(root: str | Path, dropout: float = 0.0, overwrite: bool = False) -> Path | None:
    """Render the LiDAR-only sweeps between the frames of a built-in scenario sequence into
    ``root/sweeps/`` (every sweep time of the scenario up to its last frame that is not a frame's).
    Returns the manifest path, or None when ``root`` is not a built-in scenario (no ``scenario`` /
    ``seed`` / ``rig`` in its manifest). ``dropout`` must be the one the frames were rendered with."""
    seq = Sequence(root)
    m = seq.manifest
    if not {"scenario", "seed", "rig"} <= set(m):
        return None
    out = seq.root / "sweeps"
    if (out / "manifest.json").is_file() and not overwrite:
        return out / "manifest.json"
    rig = {k: float(m["rig"][k]) for k in ("h_c", "h_l", "dx", "dy")}
    sc = get_scenario(int(m["scenario"]), seed=int(m["seed"]), h_l=rig["h_l"])
    sim = Simulator(sc, Rig(**rig), seed=int(m["seed"]), dropout=dropout)  # type: ignore[arg-type]
    frame_times = [float(f.get("lidar_time", 0.0)) for f in m["frames"]]
    times = [float(t) for t in sim.lidar_times() if t <= max(frame_times) + 1e-9]
    times = [t for t in times if min(abs(t - ft) for ft in frame_times) > 1e-6]
    remove_stale(seq.root, "sweeps")
    tmp = seq.root / f".sweeps.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        entries = []
        for k, t in enumerate(times):
            s = sim.scan_lidar(t)
            arrays = {"d": s.d, "beta": s.beta, "gamma": s.gamma, "intensity": s.intensity, "t": s.t}
            lidar = {key: v.numpy() for key, v in arrays.items()}
            lidar["ring"] = s.ring.numpy().astype(np.int16)
            np.savez_compressed(tmp / f"{k:06d}.npz", **lidar)  # type: ignore[arg-type]
            entries.append({"time": t, "pose": s.pose.tolist(), "lidar": f"{k:06d}.npz"})
        (tmp / "manifest.json").write_text(json.dumps({"format": FORMAT, "sweeps": entries}))
        if out.exists():
            shutil.rmtree(out)
        tmp.rename(out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out / "manifest.json"
