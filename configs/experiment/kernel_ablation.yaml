# @package _global_
# GP kernels x prior mean x depth space, beam hold-out on the shipped real sets and the scenarios.
#   fusionnet-eval experiment=kernel_ablation ['ablation.kernels=[spatial_grey,matern52]']
data:
  task:
    _target_: fusionnet.eval.tasks.ablation.KernelAblation
ablation:
  datasets: [kitti_object, vlp16_sample, nuscenes, scenarios]   # scenarios: the test rendering
  scenario_frames: 2                                          # frames per scenario
  kernels: [spatial_grey, spatial, matern52, anisotropic]     # configs/densifier/kernel/
  means: [constant, fill]                                     # window mean (paper) or the guided fill
  depth_spaces: [linear, log]
