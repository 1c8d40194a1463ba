"""The one frame type: a synchronised LiDAR sweep + camera image, with optional ground truth.

Every reader (KITTI, nuScenes, PCD folders, ROS bags, the VLP-16 sample), the sequence format
(built-in scenarios and imported recordings) and the DataModule produce :class:`Frame`.
"""

from __future__ import annotations

import os
import sys
import tempfile
import threading
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import cv2
import numpy as np
import torch

from fusionnet.data.budget import check_image_bytes
from fusionnet.geometry.camera import CameraModel
from fusionnet.geometry.extrinsics import Extrinsics
from fusionnet.geometry.projection import project_to_depth_map


@dataclass(eq=False)
class Frame:
    """A LiDAR sweep with the image it is paired with.

    Attributes:
        points: (N, 3) float32 LiDAR-frame points (x forward, y left, z up for every reader;
            readers rotate datasets that use other axes).
        rgb: (H, W, 3) uint8 RGB (``image`` is an alias).
        camera: the camera model of ``rgb``.
        extrinsics: LiDAR -> camera transform.
        intensity: (N,) float32 or None.
        ring: (N,) long beam index (0 = lowest beam) or None.
        name: an identifier for messages and file names.
        meta: free-form reader metadata.
        index: position in its sequence.
        times: (N,) firing times (s) or None. lidar_label: (N,) semantic ids of the returns (simulator).
        gt_range: (H, W) camera range per pixel (0 = none), gt_label: (H, W) semantic ids,
            gt_free: (H, W) bool free-space mask, gt_instance: (H, W) hazard instance ids (0 = none);
            None without ground truth. lidar_instance: (N,) hazard instance id of each return.
        pose, camera_pose: 4 x 4 world-from-LiDAR at the sweep and at the camera time.
        lidar_time, camera_time: seconds.
        h_l, h_c: LiDAR and camera heights above the floor (m) when the rig is known.
    """

    points: torch.Tensor
    rgb: np.ndarray
    camera: CameraModel
    extrinsics: Extrinsics
    intensity: torch.Tensor | None = None
    ring: torch.Tensor | None = None
    name: str = ""
    meta: dict = field(default_factory=dict)
    index: int = 0
    times: torch.Tensor | None = None
    lidar_label: torch.Tensor | None = None
    gt_range: torch.Tensor | None = None
    gt_label: torch.Tensor | None = None
    gt_free: torch.Tensor | None = None
    gt_instance: torch.Tensor | None = None
    lidar_instance: torch.Tensor | None = None
    pose: np.ndarray = field(default_factory=lambda: np.eye(4))
    camera_pose: np.ndarray = field(default_factory=lambda: np.eye(4))
    lidar_time: float = 0.0
    camera_time: float = 0.0
    h_l: float | None = None
    h_c: float | None = None

    @property
    def image(self) -> np.ndarray:
        """The RGB image (alias of ``rgb``)."""
        return self.rgb

    @property
    def has_ground_truth(self) -> bool:
        return self.gt_range is not None and self.gt_free is not None

    @cached_property
    def grey(self) -> torch.Tensor:
        """The image as grey levels in [0, 1], shape (H, W), float32."""
        return rgb_to_grey(self.rgb)

    @cached_property
    def sparse(self) -> torch.Tensor:
        """(H, W) LiDAR depth in the camera (nearest return per pixel, 0 = none)."""
        return project_to_depth_map(self.points, self.camera, self.extrinsics)


def rgb_to_grey(rgb: np.ndarray) -> torch.Tensor:
    """(H, W, 3) uint8 RGB -> (H, W) float32 grey in [0, 1] (ITU-R 601 luma, as OpenCV).

    Example:
        >>> float(rgb_to_grey(np.full((1, 1, 3), 255, np.uint8))[0, 0])
        1.0
    """
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {rgb.shape} {rgb.dtype}")
    return torch.from_numpy(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32) / 255.0)


def read_image_rgb(path: str | Path) -> np.ndarray:
    """Read an image file as (H, W, 3) uint8 RGB; a clear error if it is missing or does not decode."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"image not found: {path}")
    data = np.fromfile(str(path), dtype=np.uint8)
    check_image_bytes(data[: 1 << 20].tobytes(), path)
    img, said = decode_quietly(data) if data.size else (None, "")
    if img is None:
        why = f": {said}" if said else ""
        raise ValueError(f"{path}: image does not decode (corrupt or not an image{why})")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


_STDERR_LOCK = threading.Lock()


def decode_quietly(data: np.ndarray) -> tuple[np.ndarray | None, str]:
    """``cv2.imdecode`` with what its codecs print to the process's stderr (libpng's ``libpng
    error: IDAT: incorrect data check``, one line per damaged file) caught, not printed: the
    decoded image (None if it does not decode) and that text (the reader puts it in its error)."""
    with _STDERR_LOCK, tempfile.TemporaryFile() as sink:
        sys.stderr.flush()
        saved = os.dup(2)
        try:
            os.dup2(sink.fileno(), 2)
            img = cv2.imdecode(data, cv2.IMREAD_COLOR)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        sink.seek(0)
        said = sink.read(2000).decode(errors="replace").strip()
    return img, " ".join(said.split())
