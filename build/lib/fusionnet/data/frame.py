"""One synchronised LiDAR sweep + camera image, the unit every reader returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch

from fusionnet.geometry.camera import CameraModel
from fusionnet.geometry.extrinsics import Extrinsics


@dataclass
class LidarCameraFrame:
    """A LiDAR sweep with the image it is paired with.

    Attributes:
        points: (N, 3) float32 LiDAR-frame points (x forward, y left, z up for every reader;
            readers rotate datasets that use other axes).
        image: (H, W, 3) uint8 RGB.
        camera: the camera model of ``image``.
        extrinsics: LiDAR -> camera transform.
        intensity: (N,) float32 or None.
        ring: (N,) long beam index (0 = lowest beam) or None.
        name: an identifier for messages and file names.
    """

    points: torch.Tensor
    image: np.ndarray
    camera: CameraModel
    extrinsics: Extrinsics
    intensity: torch.Tensor | None = None
    ring: torch.Tensor | None = None
    name: str = ""
    meta: dict = field(default_factory=dict)

    def grey(self) -> torch.Tensor:
        """The image as grey levels in [0, 1], shape (H, W), float32."""
        return rgb_to_grey(self.image)


def rgb_to_grey(rgb: np.ndarray) -> torch.Tensor:
    """(H, W, 3) uint8 RGB -> (H, W) float32 grey in [0, 1] (ITU-R 601 luma, as OpenCV)."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {rgb.shape} {rgb.dtype}")
    return torch.from_numpy(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32) / 255.0)


def read_image_rgb(path: str | Path) -> np.ndarray:
    """Read an image file as (H, W, 3) uint8 RGB; a clear error if it is missing or does not decode."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"image not found: {path}")
    data = np.fromfile(str(path), dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    if img is None:
        raise ValueError(f"{path}: image does not decode (corrupt or not an image)")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
