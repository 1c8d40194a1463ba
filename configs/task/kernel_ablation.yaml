# The GP kernel ablation (fusionnet.eval.tasks.ablation.KernelAblation), chosen by
# experiment=kernel_ablation; its grid is the `ablation` node of that experiment.
_target_: fusionnet.eval.tasks.ablation.KernelAblation
datasets: ${ablation.datasets}
scenario_frames: ${ablation.scenario_frames}
kernels: ${ablation.kernels}
means: ${ablation.means}
noise_models: ${ablation.noise_models}
depth_spaces: ${ablation.depth_spaces}
range_power: ${eval.interval_range_power}
