"""The camera interface shared by the equirectangular and pinhole models.

A camera maps points in *its own frame* to continuous pixel coordinates ``uv = (u, v)``
(``u`` along the width, ``v`` down the height) plus a depth value, and back. What "depth"
means is a property of the model (:attr:`CameraModel.depth_kind`): the range ``|c|`` for the
equirectangular camera, the optical-axis distance ``z`` for a pinhole camera. In both cases
``unproject(uv, depth) == pixel_ray(uv) * depth``.

Pixel ``(row, col)`` is the one that contains ``uv``; :attr:`pixel_centre_offset` says where
its centre lies (``col + offset``): 0.5 for the equirectangular camera (pixel ``j`` spans
``[j, j + 1)``), 0 for the pinhole camera (OpenCV / KITTI convention).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import torch

from fusionnet.geometry._checks import check_points


class CameraModel(ABC):
    """Abstract camera. Subclasses set ``width``, ``height``, ``depth_kind``, ``pixel_centre_offset``."""

    width: int
    height: int
    depth_kind: str
    pixel_centre_offset: float

    @abstractmethod
    def project(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Camera-frame points (..., 3) -> ``(uv (..., 2), depth (...), valid (...) bool)``.

        Invalid points (non-finite, behind a pinhole camera, outside the field of view or the
        image) have ``valid == False``; their ``uv`` is unspecified but finite-or-nan, never wrapped.
        """

    @abstractmethod
    def pixel_ray(self, uv: torch.Tensor) -> torch.Tensor:
        """Rays (..., 3) such that ``point = ray * depth`` for pixel coordinates ``uv`` (..., 2)."""

    @abstractmethod
    def resized(self, width: int, height: int) -> CameraModel:
        """The same camera sampled at another resolution."""

    def unproject(self, uv: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        """Pixel coordinates (..., 2) and depth (...) -> camera-frame points (..., 3)."""
        if uv.shape[-1] != 2:
            raise ValueError(f"uv must have shape (..., 2), got {tuple(uv.shape)}")
        return self.pixel_ray(uv) * depth.unsqueeze(-1)

    def pixel_grid(self, dtype: torch.dtype = torch.float32, device=None) -> torch.Tensor:
        """Centres of all pixels as ``uv``, shape (H, W, 2)."""
        o = self.pixel_centre_offset
        v, u = torch.meshgrid(
            torch.arange(self.height, dtype=dtype, device=device) + o,
            torch.arange(self.width, dtype=dtype, device=device) + o,
            indexing="ij",
        )
        return torch.stack((u, v), -1)

    def rays(self, dtype: torch.dtype = torch.float32, device=None) -> torch.Tensor:
        """Ray of every pixel centre, shape (H, W, 3)."""
        return self.pixel_ray(self.pixel_grid(dtype, device))

    def pixel_index(self, uv: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(row, col)`` long tensors of the pixel containing ``uv`` (..., 2)."""
        o = self.pixel_centre_offset - 0.5
        col = torch.floor(uv[..., 0] - o)
        row = torch.floor(uv[..., 1] - o)
        col = torch.nan_to_num(col, nan=-1.0, posinf=-1.0, neginf=-1.0).clamp(-1, self.width)
        row = torch.nan_to_num(row, nan=-1.0, posinf=-1.0, neginf=-1.0).clamp(-1, self.height)
        return row.long(), col.long()

    @staticmethod
    def _check(points: torch.Tensor) -> None:
        check_points(points)
