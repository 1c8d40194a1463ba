# KITTI road frames (camera only, road masks): a transfer test of the image-only detector and the
# grey-only learned head, both trained on the built-in scenarios (the `all` settings below).
#   fusionnet-eval data=kitti_road
defaults:
  - all
  - _self_
  - /task/road@task   # replaces the scenarios' task (nulled below), not merged into it
task: null
name: kitti_road
road_root: ${paths.data_dir}/kitti_road_3frames_camera_only
road_frames:
  - {image: data_road/training/image_2/um_000000.png, gt: from_vasigiurgi/gt_road/um_road_000000.png}
  - {image: from_vasigiurgi/image_2/umm_000000.png, gt: from_vasigiurgi/gt_road/umm_road_000000.png}
  - {image: from_vasigiurgi/image_2/uu_000000.png, gt: from_vasigiurgi/gt_road/uu_road_000000.png}
