# KITTI road frames (camera only, road masks): a transfer test of the image-only detector and the
# grey-only learned head, both trained on the built-in scenarios. fusionnet-eval data=kitti_road
kind: road
name: kitti_road
root: ${paths.data_dir}/kitti_road_3frames_camera_only
frames:
  - {image: data_road/training/image_2/um_000000.png, gt: from_vasigiurgi/gt_road/um_road_000000.png}
  - {image: from_vasigiurgi/image_2/umm_000000.png, gt: from_vasigiurgi/gt_road/umm_road_000000.png}
  - {image: from_vasigiurgi/image_2/uu_000000.png, gt: from_vasigiurgi/gt_road/uu_road_000000.png}
train:                       # where the detectors are trained (the scenarios' training rendering)
  scenarios: [1, 2, 3, 4, 5, 6]
  frames: 12
  width: 512
  height: 256
  train_seed: 1
  test_seed: 0
  cache_dir: ${paths.root_dir}/outputs/sequences
