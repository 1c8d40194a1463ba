# One real VLP-16 sweep + 1280x720 pinhole camera, shipped in shared/data.
# fusionnet-eval data=vlp16_sample: every other ring in, the others scored.
kind: real
name: vlp16_sample
reader:
  _target_: fusionnet.data.vlp16_sample.read_vlp16_sample
  root: ${paths.data_dir}/vlp16_camera_1frame
frames: [null]
rings: {method: field, n: 16}
keep_every: 2
