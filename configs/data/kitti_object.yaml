# KITTI object benchmark frames (HDL-64E + colour camera 2), shipped in shared/data.
# fusionnet-eval data=kitti_object: beam hold-out (16 of 64 rings in, the others scored).
defaults:
  - /task/holdout@task
  - _self_
name: kitti_object
reader:
  _target_: fusionnet.data.readers.kitti.read_kitti_object_frame
  root: ${paths.data_dir}/kitti_object_3frames/data/object/training
  frame: "000000"
frames: ["000000", "000001", "000002"]
rings: {method: scan, n: 64}     # KITTI .bin has no ring field: recovered from the firing order
holdout: auto                    # rings | elevation_bands (LiDARs without rings) | blocks (image tiles) | auto: rings where the points form rings
bands: 16                        # elevation_bands: how many equal-count bands
block: 32                        # blocks: tile size in pixels (1 in keep_every tiles is the input)
keep_every: 4
ring_offset: 0                   # the input rings are ring % keep_every == ring_offset (another phase: 1..keep_every-1)
sensor_gp: gp_kitti              # evaluated beside `densifiers`: the GP fitted for this sensor (fusionnet-fit)
source:   # fusionnet.data.sources.RecordingSource: the frames above, read by the reader
  _target_: fusionnet.data.sources.RecordingSource
  _recursive_: false
  _convert_: all
  reader: ${data.reader}
  frames: ${data.frames}
  rings: ${data.rings}
