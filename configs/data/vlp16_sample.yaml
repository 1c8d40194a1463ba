# One real VLP-16 sweep + 1280x720 pinhole camera, shipped in shared/data.
# fusionnet-eval data=vlp16_sample: each of the 16 rings held out in turn (the other 15 are the input).
defaults:
  - /task/holdout@task
  - _self_
name: vlp16_sample
reader:
  _target_: fusionnet.data.readers.vlp16_sample.read_vlp16_sample
  root: ${paths.data_dir}/vlp16_camera_1frame
frames: [null]
rings: {method: field, n: 16}
holdout: auto                    # rings | elevation_bands (LiDARs without rings) | blocks (image tiles) | auto: rings where the points form rings
bands: 16                        # elevation_bands: how many equal-count bands
block: 32                        # blocks: tile size in pixels (1 in keep_every tiles is the input)
keep_every: 2
protocol: leave_one_out
loo_rings: null                  # hold out only these rings, e.g. [1,3,5,7,9,11,13,15]: the ones gp_vlp16's fit never read
sensor_gp: gp_vlp16              # evaluated beside `densifiers`: the GP fitted for this sensor (fusionnet-fit)
source:   # fusionnet.data.sources.RecordingSource: the frames above, read by the reader
  _target_: fusionnet.data.sources.RecordingSource
  _recursive_: false
  _convert_: all
  reader: ${data.reader}
  frames: ${data.frames}
  rings: ${data.rings}
