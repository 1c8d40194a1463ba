# KITTI object benchmark frames (HDL-64E + colour camera 2), shipped in shared/data.
_target_: fusionnet.data.kitti.read_kitti_object_frame
root: ${paths.data_dir}/kitti_object_3frames/data/object/training
frame: "000000"
