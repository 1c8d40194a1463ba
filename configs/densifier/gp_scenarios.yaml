# The paper's kernel with hyperparameters fitted (type-II ML, GPDensifier.fit, 120 iterations) on 9
# training-rendering frames of scenarios 1, 2 and 5 at 512 x 256. On test frames: same RMSE as gp.yaml
# (1.92 m) but NLL 7.5 instead of 41.6 and ±1σ / ±2σ coverage 0.79 / 0.98 instead of 0.61 / 0.94.
# Use with: fusionnet-eval densifier=gp_scenarios
defaults:
  - gp
  - _self_
kernel:
  k_p: 3.86
  k_i: 1.33e-05
  outputscale: 5.8
likelihood:
  noise_std: 0.124
