"""Log frames and their pipeline results to a Rerun recording (``rerun-sdk``, the ``viewer`` extra).

Entities, on the timelines ``frame`` (index) and ``time`` (the sweep's seconds):

* ``world/robot`` the LiDAR pose; ``world/robot/lidar`` the sweep in 3-D, coloured by height.
* ``camera/image`` the RGB image, ``camera/lidar`` the returns projected into it (coloured by depth).
* ``depth/dense`` and ``depth/std`` (metres, with Rerun's colour map and range), ``depth/sparse``.
* ``free_space/p_free``, ``free_space/p_image`` (P(free) in [0, 1]), ``free_space/memory``
  (log-odds), ``free_space/decision`` (a segmentation with a legend: free, occupied, not floor).
* ``grid/memory`` the memory grid seen from above (log-odds), ``timing/<stage>`` ms per stage.

The recording carries a default layout (:func:`blueprint`): the image with the fused decision
over it beside the 3-D sweep, then depth, its standard deviation, the memory grid and the ms per
stage. A screenshot of it: ``python scripts/viewer_screenshot.py`` (docs/figures/viewer.png).
"""

from __future__ import annotations

import numpy as np
import torch

from fusionnet.geometry.projection import project_points

DECISION = ((0, "occupied", (220, 60, 50)), (1, "free", (60, 200, 90)), (2, "not floor", (90, 90, 90)))


def _np(t) -> np.ndarray:
    return t.detach().cpu().numpy() if isinstance(t, torch.Tensor) else np.asarray(t)


def colour_by(values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """(N, 3) uint8 turbo colours of ``values`` between ``lo`` and ``hi``."""
    import cv2

    x = np.clip((values - lo) / max(hi - lo, 1e-9), 0, 1)
    return cv2.applyColorMap((x * 255).astype(np.uint8)[:, None], cv2.COLORMAP_TURBO)[:, 0, ::-1].copy()


def blueprint():
    """The default layout (module doc)."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.Spatial2DView(
                    name="image, LiDAR and fused free space", origin="/", contents=["camera/**", "free_space/decision"]
                ),  # fmt: skip
                rrb.Spatial3DView(name="sweep (3-D)", origin="world"),
            ),
            rrb.Horizontal(
                rrb.Spatial2DView(name="dense depth", origin="depth/dense"),
                rrb.Spatial2DView(name="depth std", origin="depth/std"),
                rrb.Spatial2DView(name="memory grid (log-odds)", origin="grid/memory"),
                rrb.TimeSeriesView(name="ms per stage", origin="timing"),
            ),
            row_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def log_setup(rec) -> None:
    """Static parts: the default layout, the decision legend and the world's axes (z up)."""
    import rerun as rr

    rec.send_blueprint(blueprint())
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(
        "free_space/decision", rr.AnnotationContext([(i, name, colour) for i, name, colour in DECISION]), static=True
    )


def log_frame(rec, index: int, frame, out) -> None:
    """One frame (a :class:`fusionnet.data.frame.Frame`) and its :class:`fusionnet.PipelineOutput`."""
    import rerun as rr

    rec.set_time("frame", sequence=int(index))
    rec.set_time("time", duration=float(frame.lidar_time))
    pose = np.asarray(frame.pose, dtype=np.float64)
    rec.log("world/robot", rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]))
    pts = _np(frame.points)
    pts = pts[np.isfinite(pts).all(1)]
    rec.log("world/robot/lidar", rr.Points3D(pts, colors=colour_by(pts[:, 2], -1.0, 1.5), radii=0.02))
    rec.log("camera/image", rr.Image(frame.rgb))
    proj = project_points(frame.points, frame.camera, frame.extrinsics)
    ok = _np(proj.valid)
    d = _np(proj.depth)[ok]
    rec.log("camera/lidar", rr.Points2D(_np(proj.uv)[ok], colors=colour_by(d, 0.0, 20.0), radii=1.0))
    depth = np.nan_to_num(_np(out.depth).astype(np.float32), nan=0.0)  # rows not densified: no depth (0)
    top = float(np.percentile(depth[depth > 0], 99)) if (depth > 0).any() else 1.0
    rec.log("depth/dense", rr.DepthImage(depth, meter=1.0, colormap="turbo", depth_range=(0.0, top)))
    rec.log("depth/sparse", rr.DepthImage(_np(out.sparse).astype(np.float32), meter=1.0, colormap="turbo",
                                          depth_range=(0.0, top)))  # fmt: skip
    if out.variance is not None:
        std = np.sqrt(np.clip(_np(out.variance), 0, None)).astype(np.float32)
        std = np.where(np.isfinite(std), std, 0.0).astype(np.float32)
        span = (0.0, float(np.percentile(std[std > 0], 99)) if (std > 0).any() else 1.0)
        rec.log("depth/std", rr.DepthImage(std, meter=1.0, colormap="viridis", depth_range=span))
    rec.log("free_space/p_free", rr.Image(_np(out.p_free).astype(np.float32)))
    rec.log("free_space/p_image", rr.Image(_np(out.p_image).astype(np.float32)))
    rec.log("free_space/memory", rr.Image(np.clip(_np(out.memory), -8, 8).astype(np.float32)))
    zone = _np(out.zone)
    decision = np.where(zone < 0, 2, _np(out.free).astype(np.uint8)).astype(np.uint8)
    rec.log("free_space/decision", rr.SegmentationImage(decision, opacity=0.45, draw_order=1.0))
    rec.log("grid/memory", rr.Image(np.clip(_np(out.grid.log_odds), -8, 8).astype(np.float32)))
    for stage, ms in out.ms.items():
        rec.log(f"timing/{stage}", rr.Scalars(float(ms)))
