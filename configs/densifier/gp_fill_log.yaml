# The GP on the residual of a global guided fill, in log-depth (positive by construction; far from
# data it returns the fill, so no patch seams). Hyperparameters here are starting values: fit them
# per sensor with fusionnet-fit (ML-II and variance calibration on input rings only), which
# writes e.g. gp_kitti.yaml. In log space sigma_n and sqrt(outputscale) are relative errors.
defaults:
  - gp
  - override mean: fill_guided
  - _self_
log_depth: true
likelihood:
  noise_std: 0.02
  noise_floor: 0.005
kernel:
  k_p: 100.0
  k_i: 0.01
  outputscale: 0.05
