"""Data: the frame and sequence format, sweeps, hold-out splits, frame sources and the Dataset /
DataModule here; readers of recordings in :mod:`fusionnet.data.readers`; the scenario simulator in
:mod:`fusionnet.data.sim`. The datasets and the DataModule (:mod:`fusionnet.data.datamodule`) are
imported when first named: they need Lightning (~3 s to import), which the live path does not."""

from typing import TYPE_CHECKING

from fusionnet.data.frame import Frame, read_image_rgb, rgb_to_grey
from fusionnet.data.holdout import HoldoutSplit, ring_holdout, ring_leave_one_out
from fusionnet.data.readers.importers import FORMATS, ImportReport, import_recording, read_kitti_raw_frame
from fusionnet.data.readers.kitti import read_kitti_calib, read_kitti_object_frame, read_velodyne_bin
from fusionnet.data.readers.nuscenes import read_nuscenes_lidar, read_nuscenes_sample
from fusionnet.data.readers.pcd import read_pcd, write_pcd
from fusionnet.data.readers.vlp16_sample import read_vlp16_sample
from fusionnet.data.sequence import Sequence, SequenceWriter
from fusionnet.data.sim.scenarios import SCENARIOS, Scenario, get_scenario
from fusionnet.data.sim.simulator import Rig, Simulator, compensate_motion
from fusionnet.lazy import lazy_names

if TYPE_CHECKING:
    from fusionnet.data.datamodule import DensifiedFrames, ScenarioDataModule, ScenarioScenes, SequenceDataset

_DATAMODULE = ("DensifiedFrames", "ScenarioDataModule", "ScenarioScenes", "SequenceDataset")
__getattr__ = lazy_names(__name__, dict.fromkeys(_DATAMODULE, "fusionnet.data.datamodule"))


__all__ = [
    "FORMATS",
    "DensifiedFrames",
    "ScenarioDataModule",
    "ScenarioScenes",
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
