"""Rigid LiDAR -> camera transforms.

Two parameterisations behind one type:

* the paper's (SPEC §2): camera centre at ``t = (dx, dy, h_c - h_l)`` in the LiDAR frame, axes
  parallel, optionally a small rotation (roll, pitch, yaw about the camera's x, y, z axes) for
  calibration; the camera frame then has the LiDAR's axes (x forward, y left, z up);
* a general 4x4 matrix ``T`` with ``p_cam = R p_lidar + t`` (KITTI, nuScenes, any rig).

``Extrinsics.paper(...)`` reduces to ``Extrinsics(matrix)``; both apply the same code path.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from fusionnet.geometry._checks import check_points


def rotation_from_rpy(roll: torch.Tensor, pitch: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """Rotation matrix ``Rz(yaw) @ Ry(pitch) @ Rx(roll)``, shape (..., 3, 3), differentiable."""
    roll, pitch, yaw = torch.broadcast_tensors(torch.as_tensor(roll), torch.as_tensor(pitch), torch.as_tensor(yaw))
    cr, sr = torch.cos(roll), torch.sin(roll)
    cp, sp = torch.cos(pitch), torch.sin(pitch)
    cy, sy = torch.cos(yaw), torch.sin(yaw)
    one, zero = torch.ones_like(roll), torch.zeros_like(roll)
    rx = torch.stack((one, zero, zero, zero, cr, -sr, zero, sr, cr), -1).unflatten(-1, (3, 3))
    ry = torch.stack((cp, zero, sp, zero, one, zero, -sp, zero, cp), -1).unflatten(-1, (3, 3))
    rz = torch.stack((cy, -sy, zero, sy, cy, zero, zero, zero, one), -1).unflatten(-1, (3, 3))
    return rz @ ry @ rx


# The paper's rig (SPEC §1), in metres: the single Python copy of configs/sensor/paper.yaml, used
# only as defaults of functions called outside the configs.
PAPER_RIG = {"h_c": 0.55, "h_l": 0.61, "dx": 0.50, "dy": 0.07}


class Extrinsics:
    """A rigid transform from the LiDAR frame into a camera frame.

    Args:
        matrix: (4, 4) homogeneous transform, ``p_cam = matrix @ [p_lidar, 1]``.

    The last row must be ``[0, 0, 0, 1]`` and the rotation block a rotation: orthonormal (checked
    to 1e-3, so that rounded calibration files pass) with determinant +1 (a mirror is refused).
    """

    def __init__(self, matrix: torch.Tensor | Sequence):
        m = torch.as_tensor(matrix)
        if not m.is_floating_point():
            m = m.double()
        if m.shape == (3, 4):
            m = torch.cat((m, torch.tensor([[0, 0, 0, 1]], dtype=m.dtype, device=m.device)), 0)
        if m.shape != (4, 4):
            raise ValueError(f"extrinsic matrix must be 4x4 (or 3x4), got {tuple(m.shape)}")
        if not torch.isfinite(m).all():
            raise ValueError("extrinsic matrix has non-finite entries")
        last = torch.tensor([0, 0, 0, 1], dtype=m.dtype, device=m.device)
        if not torch.allclose(m[3], last, atol=1e-9):
            raise ValueError(f"extrinsic matrix last row must be [0, 0, 0, 1], got {m[3].tolist()}")
        r = m[:3, :3]
        eye = torch.eye(3, dtype=m.dtype, device=m.device)
        if not torch.allclose(r @ r.T, eye, atol=1e-3):
            raise ValueError("extrinsic rotation block is not orthonormal (tolerance 1e-3)")
        if float(torch.linalg.det(r.double())) < 0:
            raise ValueError("extrinsic rotation block is a reflection (determinant -1), not a rotation")
        self.matrix = m

    @classmethod
    def paper(
        cls,
        h_c: float = PAPER_RIG["h_c"],
        h_l: float = PAPER_RIG["h_l"],
        dx: float = PAPER_RIG["dx"],
        dy: float = PAPER_RIG["dy"],
        rpy: Sequence[float] = (0.0, 0.0, 0.0),
        dtype: torch.dtype = torch.float64,
    ) -> Extrinsics:
        """The paper's parameterisation (SPEC §2); defaults are the paper's rig.

        The camera frame keeps the LiDAR's axes (x forward, y left, z up); ``rpy`` is an
        optional small camera rotation, applied as ``p_cam = R^T (p - t)``.
        """
        t = torch.tensor([dx, dy, h_c - h_l], dtype=dtype)
        rot = rotation_from_rpy(*(torch.tensor(float(a), dtype=dtype) for a in rpy))
        m = torch.eye(4, dtype=dtype)
        m[:3, :3] = rot.T
        m[:3, 3] = -(rot.T @ t)
        return cls(m)

    @property
    def rotation(self) -> torch.Tensor:
        return self.matrix[:3, :3]

    @property
    def up(self) -> torch.Tensor:
        """The LiDAR frame's z axis (the floor's normal for a level LiDAR) in camera coordinates (3,)."""
        return self.rotation[:, 2]

    @property
    def translation(self) -> torch.Tensor:
        return self.matrix[:3, 3]

    @property
    def camera_centre(self) -> torch.Tensor:
        """Camera centre in the LiDAR frame, shape (3,)."""
        return -(self.rotation.T @ self.translation)

    def inverse(self) -> Extrinsics:
        return Extrinsics(torch.linalg.inv(self.matrix))

    def compose(self, other: Extrinsics | torch.Tensor) -> Extrinsics:
        """``self @ other``: first ``other``, then ``self``."""
        om = other.matrix if isinstance(other, Extrinsics) else torch.as_tensor(other)
        return Extrinsics(self.matrix @ om.to(self.matrix))

    def apply(self, points: torch.Tensor) -> torch.Tensor:
        """Transform LiDAR-frame points (..., 3) into the camera frame; keeps the points' dtype."""
        check_points(points)
        m = self.matrix.to(device=points.device, dtype=points.dtype)
        return points @ m[:3, :3].T + m[:3, 3]

    __call__ = apply

    def to(self, *args, **kwargs) -> Extrinsics:
        return Extrinsics(self.matrix.to(*args, **kwargs))

    def __repr__(self) -> str:
        return f"Extrinsics(t={self.translation.tolist()}, R={self.rotation.tolist()})"


def lidar_to_camera_angles(
    d: torch.Tensor,
    beta: torch.Tensor,
    gamma_l: torch.Tensor,
    h_c: float | torch.Tensor = PAPER_RIG["h_c"],
    h_l: float | torch.Tensor = PAPER_RIG["h_l"],
    dx: float | torch.Tensor = 0.50,
    dy: float | torch.Tensor = 0.07,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Camera latitude/longitude of LiDAR returns (paper eqs. 3 and corrected 5, SPEC §2).

    Vector form: ``c = p - (dx, dy, h_c - h_l)``, ``alpha = asin(-c_z / |c|)``,
    ``gamma_c = atan2(c_y, c_x)``. It equals ``tan(gamma_c) = (d cosb sing - dy) / (d cosb cosg - dx)``
    and ``tan(alpha) = ((h_c - h_l) + d sinb) cos(gamma_c) / (d cosb cosg - dx)``.

    Args:
        d: range, shape (...), metres.
        beta: LiDAR latitude (positive below the horizon), radians, broadcastable.
        gamma_l: LiDAR longitude (positive left), radians, broadcastable.
        h_c, h_l, dx, dy: extrinsics (floats or tensors broadcastable to ``d``; differentiable).

    Returns:
        ``(alpha, gamma_c)`` in radians, same dtype as the inputs.

    Example:
        >>> a, g = lidar_to_camera_angles(torch.tensor(10.0), torch.tensor(0.0), torch.tensor(0.0))
        >>> # the camera sits 7 cm left of and 6 cm below the LiDAR: the point appears to the
        >>> # right (gamma_c < 0) and above the camera's horizon (alpha < 0)
        >>> bool(g < 0), bool(a < 0)
        (True, True)
    """
    d = torch.as_tensor(d)
    if not d.is_floating_point():
        d = d.float()
    dt, dev = d.dtype, d.device
    beta = torch.as_tensor(beta, dtype=dt, device=dev)
    gamma_l = torch.as_tensor(gamma_l, dtype=dt, device=dev)
    cb = torch.cos(beta)
    cx = d * cb * torch.cos(gamma_l) - torch.as_tensor(dx, dtype=dt, device=dev)
    cy = d * cb * torch.sin(gamma_l) - torch.as_tensor(dy, dtype=dt, device=dev)
    cz = -d * torch.sin(beta) - (
        torch.as_tensor(h_c, dtype=dt, device=dev) - torch.as_tensor(h_l, dtype=dt, device=dev)
    )
    alpha = torch.atan2(-cz, torch.sqrt(cx * cx + cy * cy))
    gamma_c = torch.atan2(cy, cx)
    return alpha, gamma_c
