"""Geometry: LiDAR models, extrinsics, camera models, projection and calibration (SPEC §1-2)."""

from fusionnet.geometry.calibration import (
    OPTICAL_FROM_BODY,
    TARGET_SIZE,
    CalibrationResult,
    calibrate_extrinsics,
    target_circle_centres,
)
from fusionnet.geometry.camera import CameraModel
from fusionnet.geometry.equirectangular import EquirectangularCamera, equirectangular_project
from fusionnet.geometry.extrinsics import Extrinsics, lidar_to_camera_angles, rotation_from_rpy
from fusionnet.geometry.lidar import (
    HDL32E,
    HDL64E,
    LIDAR_MODELS,
    VLP16,
    LidarModel,
    NotRings,
    cartesian_to_polar,
    estimate_rings,
    get_lidar_model,
    polar_to_cartesian,
)
from fusionnet.geometry.pinhole import PinholeCamera, pinhole_project
from fusionnet.geometry.projection import (
    ProjectedPoints,
    project_points,
    project_to_depth_map,
    splat_nearest,
)

__all__ = [
    "HDL32E",
    "HDL64E",
    "LIDAR_MODELS",
    "OPTICAL_FROM_BODY",
    "TARGET_SIZE",
    "VLP16",
    "CalibrationResult",
    "CameraModel",
    "EquirectangularCamera",
    "Extrinsics",
    "LidarModel",
    "PinholeCamera",
    "ProjectedPoints",
    "calibrate_extrinsics",
    "cartesian_to_polar",
    "equirectangular_project",
    "estimate_rings",
    "NotRings",
    "get_lidar_model",
    "lidar_to_camera_angles",
    "pinhole_project",
    "polar_to_cartesian",
    "project_points",
    "project_to_depth_map",
    "rotation_from_rpy",
    "splat_nearest",
    "target_circle_centres",
]
