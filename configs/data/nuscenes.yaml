# One nuScenes keyframe (HDL-32E + six cameras), shipped in shared/data.
_target_: fusionnet.data.nuscenes.read_nuscenes_sample
root: ${paths.data_dir}/nuscenes_1sample
camera: CAM_FRONT
