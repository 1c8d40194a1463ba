# @package _global_
# GP kernels x prior mean x depth space x noise model, beam hold-out on the shipped real sets and the scenarios.
#   fusionnet-eval experiment=kernel_ablation ['ablation.kernels=[spatial_grey,matern52]']
defaults:
  - _self_
  - /task/kernel_ablation@data.task   # replaces the data config's task (nulled below)
data:
  task: null
ablation:
  datasets: [kitti_object, vlp16_sample, nuscenes, scenarios]   # scenarios: the test rendering
  scenario_frames: 2                                          # frames per scenario
  kernels: [spatial_grey, spatial, matern52, anisotropic]     # configs/densifier/kernel/
  means: [constant, fill, dct]                                # window mean (paper), the guided fill, the 1/4-res DCT fill
  noise_models: [gaussian, student_t]                         # the paper's, or heavy-tailed (leave-one-out IRLS)
  depth_spaces: [linear, log]
