"""Data: readers (KITTI, PCD, nuScenes, VLP-16 sample, ROS bags), the scenario simulator, the
sequence format, hold-out splits, and the Dataset / DataModule."""

from fusionnet.data.datamodule import DensifiedFrames, ScenarioDataModule, SequenceDataset
from fusionnet.data.frame import Frame, read_image_rgb, rgb_to_grey
from fusionnet.data.holdout import HoldoutSplit, ring_holdout, ring_leave_one_out
from fusionnet.data.importers import FORMATS, ImportReport, import_recording, read_kitti_raw_frame
from fusionnet.data.kitti import read_kitti_calib, read_kitti_object_frame, read_velodyne_bin
from fusionnet.data.nuscenes import read_nuscenes_lidar, read_nuscenes_sample
from fusionnet.data.pcd import read_pcd, write_pcd
from fusionnet.data.scenarios import SCENARIOS, Scenario, get_scenario
from fusionnet.data.sequence import Sequence, SequenceWriter
from fusionnet.data.simulator import Rig, Simulator, compensate_motion
from fusionnet.data.vlp16_sample import read_vlp16_sample

__all__ = [
    "FORMATS",
    "DensifiedFrames",
    "ScenarioDataModule",
    "SequenceDataset",
    "SCENARIOS",
    "HoldoutSplit",
    "ImportReport",
    "Frame",
    "Rig",
    "Scenario",
    "Sequence",
    "SequenceWriter",
    "Simulator",
    "compensate_motion",
    "get_scenario",
    "import_recording",
    "read_image_rgb",
    "read_kitti_calib",
    "read_kitti_object_frame",
    "read_kitti_raw_frame",
    "read_nuscenes_lidar",
    "read_nuscenes_sample",
    "read_pcd",
    "read_vlp16_sample",
    "read_velodyne_bin",
    "rgb_to_grey",
    "ring_holdout",
    "ring_leave_one_out",
    "write_pcd",
]
