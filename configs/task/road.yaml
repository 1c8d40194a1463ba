# The camera-only KITTI road transfer task (fusionnet.eval.tasks.RoadTransferEvaluation), included
# by data=kitti_road: the detectors are trained on the scenarios' training renderings.
_target_: fusionnet.eval.tasks.RoadTransferEvaluation
name: ${data.name}
road_root: ${data.road_root}
road_frames: ${data.road_frames}
figures: ${eval.figures}
