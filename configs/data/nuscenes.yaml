# One nuScenes keyframe (HDL-32E + six cameras), shipped in shared/data; CAM_FRONT by default.
# fusionnet-eval data=nuscenes: 16 of 32 rings in, the others scored.
defaults:
  - /task/holdout@task
  - _self_
name: nuscenes
reader:
  _target_: fusionnet.data.readers.nuscenes.read_nuscenes_sample
  root: ${paths.data_dir}/nuscenes_1sample
  camera: CAM_FRONT
frames: [null]
rings: {method: field, n: 32}
holdout: auto                    # rings | elevation_bands (LiDARs without rings) | blocks (image tiles) | auto: rings where the points form rings
bands: 16                        # elevation_bands: how many equal-count bands
block: 32                        # blocks: tile size in pixels (1 in keep_every tiles is the input)
keep_every: 2
ring_offset: 0                   # the input rings are ring % keep_every == ring_offset (another phase: 1..keep_every-1)
sensor_gp: gp_nuscenes              # evaluated beside `densifiers`: the GP fitted for this sensor (fusionnet-fit)
source:   # fusionnet.data.sources.RecordingSource: the frames above, read by the reader
  _target_: fusionnet.data.sources.RecordingSource
  _recursive_: false
  _convert_: all
  reader: ${data.reader}
  frames: ${data.frames}
  rings: ${data.rings}
