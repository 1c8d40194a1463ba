"""Simulate a scenario into a sequence folder (the body of ``fusionnet-simulate``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from tqdm import tqdm

from fusionnet.data.scenarios import get_scenario
from fusionnet.data.sequence import SequenceWriter
from fusionnet.data.simulator import CAMERA_FPS, LIDAR_HZ, Rig, Simulator
from fusionnet.geometry.equirectangular import EquirectangularCamera


def select_sweeps(times: np.ndarray, frames: int | None) -> np.ndarray:
    """All sweep times, or ``frames`` of them evenly spaced over the sequence (first and last included)."""
    if frames is None or frames >= len(times):
        return times
    if frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    return times[np.unique(np.round(np.linspace(0, len(times) - 1, frames)).astype(int))]


def simulate_sequence(
    scenario: int | str,
    out: str | Path,
    frames: int | None = None,
    seed: int = 0,
    width: int = 1024,
    height: int = 512,
    dropout: float = 0.01,
    lost_beam: int | None = None,
    progress: bool = True,
    times: list[float] | None = None,
    rig: dict | None = None,
) -> Path:
    """Render the paired (sweep, camera frame) samples of a scenario and write them as a sequence.

    Args:
        rig: ``{"h_c", "h_l", "dx", "dy"}`` (m; ``configs/sensor/``); None = the paper's rig.

    Returns the sequence folder (``fusionnet.viz.figures.write_preview`` draws a preview of it).
    """
    sc = get_scenario(scenario)
    geometry = {k: float(v) for k, v in (rig or {}).items() if k in ("h_c", "h_l", "dx", "dy")}
    platform = Rig(camera=EquirectangularCamera(width, height), **geometry)  # type: ignore[arg-type]
    sim = Simulator(sc, platform, seed=seed, dropout=dropout, lost_beam=lost_beam)
    sweeps = np.asarray(times, dtype=np.float64) if times is not None else select_sweeps(sim.lidar_times(), frames)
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
    }
    w = SequenceWriter(out, platform.camera, platform.extrinsics, meta)
    for t in tqdm(sweeps, desc=f"scenario {sc.id}", disable=not progress, unit="frame"):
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
        }
        gt = {"range": cam.range.numpy().astype(np.float32), "label": cam.label.numpy(), "free": cam.free.numpy()}
        w.add(cam.rgb, lidar, sweep.pose, gt, lidar_time=float(t), camera_time=tc, camera_pose=cam.pose.tolist())
    w.close()
    return out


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
