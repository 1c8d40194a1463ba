"""Your robot's sensors in a few lines: the camera, the LiDAR -> camera extrinsics and the LiDAR's
height above the floor, from a ``calib.json`` (``fusionnet-calib`` writes one) or a reader's frame.

A LiDAR height the calibration does not give is estimated from a sweep's floor returns
(:func:`estimate_lidar_height`: a robust plane fit, reported with its residual and tilt), or refused
in one line that says how to give it.

Example:
    >>> import json, tempfile, torch
    >>> calib = {"K": [[500, 0, 320], [0, 500, 240], [0, 0, 1]], "width": 640, "height": 480,
    ...          "lidar_to_camera": [[0, -1, 0, 0], [0, 0, -1, 0], [1, 0, 0, 0], [0, 0, 0, 1]]}
    >>> path = tempfile.mktemp(suffix=".json"); _ = open(path, "w").write(json.dumps(calib))
    >>> r = torch.linspace(2, 10, 60)
    >>> floor = torch.stack(torch.meshgrid(r, torch.linspace(-5, 5, 60), indexing="ij"), -1).reshape(-1, 2)
    >>> sweep = torch.cat((floor, torch.full((len(floor), 1), -0.8)), 1)  # a floor 0.8 m below the LiDAR
    >>> rig = Rig.from_calib(path, points=sweep)
    >>> round(rig.h_l, 3), rig.floor.inliers, round(rig.floor.tilt_deg, 6)
    (0.8, 3600, 0.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from fusionnet.data.readers.cloud import camera_from_calib, read_json
from fusionnet.geometry.camera import CameraModel
from fusionnet.geometry.extrinsics import Extrinsics
from fusionnet.pipeline import Pipeline


@dataclass(frozen=True)
class FloorFit:
    """A LiDAR height estimated from a sweep: ``h_l`` (m, the distance from the LiDAR to the floor
    plane), the RMS ``residual`` (m) of the floor returns about the plane, their count, the plane's
    tilt (degrees) in the LiDAR frame and its unit ``normal`` (3,) there."""

    h_l: float
    residual: float
    inliers: int
    tilt_deg: float
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def leveling(self) -> np.ndarray:
        """The 3 x 3 rotation that turns the LiDAR frame level (the floor's normal onto z, the
        smallest rotation: the heading is kept)."""
        n = np.asarray(self.normal, dtype=np.float64)
        z = np.array([0.0, 0.0, 1.0])
        v, c = np.cross(n, z), float(n @ z)
        s2 = float(v @ v)
        if s2 < 1e-18:
            return np.eye(3)
        vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
        return np.eye(3) + vx + vx @ vx * ((1 - c) / s2)

    def __str__(self) -> str:
        return (f"LiDAR {self.h_l:.3f} m above the floor plane (fitted to {self.inliers} returns, residual "
                f"{self.residual * 100:.1f} cm, tilt {self.tilt_deg:.1f} deg)")  # fmt: skip


MIN_FLOOR_RETURNS = 50


def estimate_lidar_height(points, max_range: float = 15.0, band: float = 0.15) -> FloorFit:
    """The LiDAR's height from a sweep's floor returns (N, 3) in the LiDAR frame: the densest 2 cm
    height band of the returns below the LiDAR between 1 m and ``max_range`` seeds a plane
    ``z = a + b x + c y``, refitted five times by least squares to the returns within ``band`` of it,
    then within 3 noise sigmas below and 2 above (at least 3 cm; the noise measured on the returns
    below the plane, as objects stand above it). A ValueError in one line when fewer than
    :data:`MIN_FLOOR_RETURNS` returns lie on it (no floor in view: give the height instead)."""
    p = torch.as_tensor(points).detach().cpu().double().numpy()
    if p.ndim != 2 or p.shape[1] < 3:
        raise ValueError(f"points must be an (N, 3) array, got shape {p.shape}")
    p = p[np.isfinite(p[:, :3]).all(1), :3]
    r = np.hypot(p[:, 0], p[:, 1])
    low = p[(r > 1.0) & (r < max_range) & (p[:, 2] < -0.05)]
    hint = "no floor to fit the LiDAR height to; give it (h_l=<metres>, or 'h_l' in the calib.json)"
    if len(low) < MIN_FLOOR_RETURNS:
        raise ValueError(f"{hint}: {len(low)} returns lie below the LiDAR within {max_range:g} m")
    counts, edges = np.histogram(low[:, 2], bins=np.arange(low[:, 2].min(), 0.0 + 0.02, 0.02))
    z0 = float(edges[np.argmax(counts)] + 0.01)
    coef, lo, hi = np.array([z0, 0.0, 0.0]), band, band
    design = np.column_stack((np.ones(len(low)), low[:, 0], low[:, 1]))
    for _ in range(5):
        res = low[:, 2] - design @ coef
        inl = (res > -lo) & (res < hi)
        if int(inl.sum()) < MIN_FLOOR_RETURNS:
            raise ValueError(f"{hint}: only {int(inl.sum())} returns lie on a plane")
        coef = np.linalg.lstsq(design[inl], low[inl, 2], rcond=None)[0]
        res = low[:, 2] - design @ coef
        below = res[inl & (res < 0)]  # only noise puts a floor return below the floor; objects stand above
        sigma = 1.4826 * float(np.median(np.abs(below))) if below.size else 0.0
        lo, hi = max(3.0 * sigma, 0.03), max(2.0 * sigma, 0.03)
    inl = (res > -lo) & (res < hi)
    a, b, c = (float(v) for v in coef)
    norm = math.sqrt(1.0 + b * b + c * c)
    if a >= 0:
        raise ValueError(f"{hint}: the fitted plane is not below the LiDAR")
    return FloorFit(-a / norm, float(np.sqrt(np.mean(res[inl] ** 2))), int(inl.sum()),
                    math.degrees(math.atan(math.hypot(b, c))), (-b / norm, -c / norm, 1.0 / norm))  # fmt: skip


@dataclass
class Rig:
    """A camera + LiDAR rig: the camera model, the LiDAR -> camera extrinsics, the LiDAR height above
    the floor ``h_l`` (m), the camera's ``h_c`` (None: from the extrinsics) and, when ``h_l`` was
    estimated, the fit (:class:`FloorFit`).

    The pipeline takes the LiDAR frame as level (z along the floor's normal). A fitted floor also
    gives the LiDAR's tilt: :meth:`levelled` turns a sweep (and :meth:`levelled_pose` its pose) into
    the level frame and :meth:`pipeline` uses the extrinsics from that frame, so a LiDAR mounted a
    degree or two off level is not read as a floor rising ahead.
    """

    camera: CameraModel
    extrinsics: Extrinsics
    h_l: float
    h_c: float | None = None
    floor: FloorFit | None = None

    @property
    def leveling(self) -> np.ndarray:
        """The 3 x 3 rotation into the level frame (identity without a fitted floor)."""
        return np.eye(3) if self.floor is None else self.floor.leveling()

    def levelled(self, points) -> torch.Tensor:
        """A sweep (N, 3) in the level LiDAR frame, float32 (what :meth:`pipeline` expects)."""
        p = torch.as_tensor(points)
        r = torch.as_tensor(self.leveling, dtype=torch.float64, device=p.device)
        return (p.double() @ r.T).float()

    def levelled_pose(self, pose) -> np.ndarray:
        """A 4 x 4 world-from-LiDAR pose as world-from-level-LiDAR."""
        m = np.eye(4)
        m[:3, :3] = self.leveling.T
        return np.asarray(pose, dtype=np.float64) @ m

    @property
    def level_extrinsics(self) -> Extrinsics:
        """Level LiDAR frame -> camera."""
        m = torch.eye(4, dtype=torch.float64)
        m[:3, :3] = torch.from_numpy(self.leveling.T)
        return Extrinsics(self.extrinsics.matrix.double() @ m)

    def __post_init__(self):
        if not isinstance(self.camera, CameraModel) or not isinstance(self.extrinsics, Extrinsics):
            raise TypeError("camera must be a CameraModel and extrinsics an Extrinsics")
        h = self.h_l
        if isinstance(h, bool) or not isinstance(h, int | float) or not math.isfinite(h) or h <= 0:
            raise ValueError(f"h_l must be a positive height in metres, got {h!r}")

    @classmethod
    def from_calib(cls, path: str | Path, h_l: float | None = None, points=None, h_c: float | None = None) -> Rig:
        """The rig of a ``calib.json`` (``K``, ``width``, ``height``, ``lidar_to_camera``, optional
        ``dist``, ``h_l``, ``h_c``). ``h_l`` given here wins over the file's; without either it is
        estimated from ``points`` (a sweep, :func:`estimate_lidar_height`); without points it is
        refused in one line that says how to give it."""
        path = Path(path)
        calib = read_json(path, "calibration")
        camera, extrinsics = camera_from_calib(calib, str(path))
        given = {k: calib.get(k) for k in ("h_l", "h_c") if isinstance(calib, dict)}
        for k, v in given.items():
            if v is not None and (isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v)):
                raise ValueError(f"{path}: {k!r} must be a height in metres, got {v!r:.80}")
        h_l = given.get("h_l") if h_l is None else h_l
        h_c = given.get("h_c") if h_c is None else h_c
        return cls._with_height(camera, extrinsics, h_l, points, h_c, str(path))

    @classmethod
    def from_frame(cls, frame, h_l: float | None = None) -> Rig:
        """The rig of a reader's :class:`~fusionnet.data.frame.Frame` (its camera and extrinsics;
        ``h_l`` given, else the frame's, else estimated from the frame's sweep)."""
        h = h_l if h_l is not None else frame.h_l
        return cls._with_height(frame.camera, frame.extrinsics, h, frame.points, frame.h_c, frame.name or "frame")

    @classmethod
    def _with_height(cls, camera, extrinsics, h_l, points, h_c, where: str) -> Rig:
        if h_l is not None:
            return cls(camera, extrinsics, float(h_l), None if h_c is None else float(h_c))
        if points is None:
            raise ValueError(f"{where}: no LiDAR height; give it (h_l=<metres>, or 'h_l' in the calib.json) or a "
                             "sweep to estimate it from (points=...)")  # fmt: skip
        try:
            fit = estimate_lidar_height(points)
        except ValueError as e:
            raise ValueError(f"{where}: {e}") from None
        return cls(camera, extrinsics, fit.h_l, None if h_c is None else float(h_c), fit)

    def pipeline(self, **kwargs) -> Pipeline:
        """A :class:`fusionnet.Pipeline` for this rig, in the level LiDAR frame: give it
        ``rig.levelled(points)`` (other arguments as the Pipeline's)."""
        return Pipeline(self.camera, self.level_extrinsics, h_l=self.h_l, h_c=self.h_c, **kwargs)
