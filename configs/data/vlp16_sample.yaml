# One real VLP-16 sweep + 1280x720 pinhole camera, shipped in shared/data.
_target_: fusionnet.data.vlp16_sample.read_vlp16_sample
root: ${paths.data_dir}/vlp16_camera_1frame
