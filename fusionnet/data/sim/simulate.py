"""Simulate a scenario into a sequence folder (the body of ``fusionnet-simulate``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fusionnet.data.sequence import SequenceWriter
from fusionnet.data.sim.scenarios import get_scenario
from fusionnet.data.sim.simulator import CAMERA_FPS, LIDAR_HZ, Rig, Simulator
from fusionnet.geometry.equirectangular import EquirectangularCamera
from fusionnet.progress import track

SCENE_VERSION = 2
"""Bumped when the built-in scenes change (2: seeded hazards); part of the cache paths and keys."""


def select_sweeps(times: np.ndarray, frames: int | None, include=()) -> np.ndarray:
    """All sweep times, or ``frames`` of them evenly spaced over the sequence (first and last included)
    plus the sweeps nearest to each time in ``include`` (the hazards' events), in time order."""
    if frames is None or frames >= len(times):
        return times
    if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 1:
        raise ValueError(f"frames must be an integer >= 1 (or null for all), got {frames!r}")
    idx = set(np.round(np.linspace(0, len(times) - 1, frames)).astype(int).tolist())
    idx |= {int(np.argmin(np.abs(times - t))) for t in include if t is not None}
    return times[sorted(idx)]


def simulate_sequence(
    scenario: int | str,
    out: str | Path,
    frames: int | None = None,
    seed: int = 0,
    width: int = 1024,
    height: int = 512,
    dropout: float = 0.01,
    lost_beam: int | None = None,
    rig: dict | None = None,
    overwrite: bool = False,
) -> Path:
    """Render the paired (sweep, camera frame) samples of a scenario and write them as a sequence.

    Args:
        rig: ``{"h_c", "h_l", "dx", "dy"}`` (m; ``configs/sensor/``); None = the paper's rig.
        overwrite: replace an existing non-empty ``out`` (else ``FileExistsError``). The sequence is
            written atomically (:class:`~fusionnet.data.sequence.SequenceWriter`).

    Returns the sequence folder (``fusionnet.viz.figures.write_preview`` draws a preview of it).
    """
    geometry = {k: float(v) for k, v in (rig or {}).items() if k in ("h_c", "h_l", "dx", "dy")}
    sc = get_scenario(scenario, seed=seed, h_l=geometry.get("h_l", 0.61))
    platform = Rig(camera=EquirectangularCamera(width, height), **geometry)  # type: ignore[arg-type]
    sim = Simulator(sc, platform, seed=seed, dropout=dropout, lost_beam=lost_beam)
    events = [h.blind_time if h.blind_time is not None else h.event_time for h in sc.hazards]
    sweeps = select_sweeps(sim.lidar_times(), frames, events)
    out = Path(out)
    meta = {
        "name": f"scenario{sc.id}",
        "scenario": sc.id,
        "scenario_name": sc.name,
        "description": sc.description,
        "seed": seed,
        "camera_fps": CAMERA_FPS,
        "lidar_hz": LIDAR_HZ,
        "lidar_model": platform.lidar.name,
        "lidar_elevations_deg": list(platform.lidar.elevations_deg),
        "rig": {"h_c": platform.h_c, "h_l": platform.h_l, "dx": platform.dx, "dy": platform.dy},
        "ground_truth": True,
        "objects": object_list(sc.scene),
        "hazards": [h.to_dict() for h in sc.hazards],
    }
    w = SequenceWriter(out, platform.camera, platform.extrinsics, meta, overwrite=overwrite)
    try:
        _render_all(sim, sweeps, w, sc.id)
    except BaseException:
        w.abort()
        raise
    w.close()
    return out


def _render_all(sim, sweeps, w, sid: int) -> None:
    for t in track(sweeps, f"render scenario {sid}"):  # a bar on a terminal only (fusionnet.progress)
        sweep = sim.scan_lidar(float(t))
        tc = sim.paired_camera_time(float(t))
        cam = sim.render_camera(tc)
        lidar = {
            "d": sweep.d.numpy(),
            "beta": sweep.beta.numpy(),
            "gamma": sweep.gamma.numpy(),
            "intensity": sweep.intensity.numpy(),
            "ring": sweep.ring.numpy().astype(np.int16),
            "t": sweep.t.numpy(),
            "label": sweep.label.numpy(),
            "instance": sweep.instance.numpy(),
        }
        gt = {"range": cam.range.numpy().astype(np.float32), "label": cam.label.numpy(), "free": cam.free.numpy()}
        gt["instance"] = cam.instance.numpy()
        w.add(cam.rgb, lidar, sweep.pose, gt, lidar_time=float(t), camera_time=tc, camera_pose=cam.pose.tolist())


def object_list(scene) -> list[dict]:
    """The scene's objects (world frame, metres) for the manifest: kind, label and geometry."""
    out = [
        {
            "kind": "floor",
            "label": "floor",
            "z": 0.0,
            "texture": scene.floor.texture,
            "zones": [{"x_start": x, "texture": m.texture} for x, m in scene.floor_zones],
        }
    ]
    out += [{"kind": "box", "label": b.label, "lo": list(b.lo), "hi": list(b.hi)} for b in scene.boxes]
    out += [
        {"kind": "cylinder", "label": c.label, "centre": list(c.centre), "radius": c.radius, "z": list(c.z)}
        for c in scene.cylinders
    ]
    out += [
        {
            "kind": "sphere",
            "label": s.label,
            "centre": list(s.centre),
            "radius": s.radius,
            "velocity": list(s.velocity),
            "t0": s.t0,
            "active": list(s.active),
        }
        for s in scene.spheres
    ]
    return out
