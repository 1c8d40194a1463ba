# Ablation: spatial closeness only (the grey-level factor switched off); otherwise as gp.yaml.
_target_: fusionnet.densify.GPDensifier
kernel:
  _target_: fusionnet.densify.SpatialKernel
  k_p: 22.4
  outputscale: 3.06
noise_std: 0.06
noise_floor: 0.03
patch_size: 16
context: 8
mean: constant
chunk_size: 32
