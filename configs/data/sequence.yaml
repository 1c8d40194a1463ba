# A sequence folder written by fusionnet-import (or fusionnet-simulate): beam hold-out evaluation.
#   fusionnet-eval data=sequence data.path=outputs/imported/kitti data.rings.n=64 data.keep_every=4
defaults:
  - /task/holdout@task
  - _self_
name: sequence
path: ???
rings: {method: field, n: 16}   # field: use the stored ring; elevation / scan: estimate it
holdout: auto                    # rings | elevation_bands (LiDARs without rings) | blocks (image tiles) | auto: rings where the points form rings
bands: 16                        # elevation_bands: how many equal-count bands
block: 32                        # blocks: tile size in pixels (1 in keep_every tiles is the input)
keep_every: 2
ring_offset: 0                   # the input rings are ring % keep_every == ring_offset (another phase: 1..keep_every-1)
sensor_gp: gp_robust   # evaluated beside `densifiers`; fit one for your sensor: fusionnet-fit data=sequence ...
source:   # fusionnet.data.sources.SequenceSource
  _target_: fusionnet.data.sources.SequenceSource
  _convert_: all
  path: ${oc.select:data.path,null}   # unset (???): the source says so when it is built
  rings: ${data.rings}
