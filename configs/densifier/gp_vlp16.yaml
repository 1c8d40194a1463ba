# Fitted by: fusionnet-fit data=vlp16_sample base=gp_robust objective=holdout '+grid.context=[8,24]' out=configs/densifier/gp_vlp16.yaml
# Grid of 256 settings scored on the leave-one-out inside the rings ring % 2 == 0 (rows merged x2)
# of 1 frames (pooled RMSE 4.357 m); intervals calibrated there (±1σ 0.683,
# ±2σ 0.915: variance_factors.spread, variance_factors.scale). Only rings ring % 2 == 0 were read; leave-one-out scores every ring, so the clean hold-out is the rings with ring % 2 != 0 (data.loo_rings).
defaults:
  - gp_robust
  - _self_
mean:
  prior:
    s: 1000
kernel:
  k_p_rows: 400
  k_p: 64
  k_i: 0.01
  outputscale: 1
context: 24
likelihood:
  noise_std: 0.3
variance_factors:
  spread: 100
  scale: 0.247834
  prior_scale: 1.69115
