# fusionnet-project: project real LiDAR sweeps into their images and write range-coloured overlays.
# Usage: fusionnet-project [frames=[vlp16_sample,kitti_object]] [radius=2]
defaults:
  - paths: default
  - _self_

frames: [vlp16_sample, kitti_object, nuscenes]
radius: 2
max_depth: 40.0

hydra:
  run:
    dir: outputs/project/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
