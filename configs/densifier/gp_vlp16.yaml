# Fitted by: python scripts/fit_gp.py --data vlp16_sample --base gp_robust --objective holdout --grid context=8,24 --out configs/densifier/gp_vlp16.yaml
# Grid of 256 settings scored on the scale-matched hold-out inside the input rings (1 in 2)
# of 1 frames (pooled RMSE 3.462 m); intervals calibrated there (±1σ 0.683,
# ±2σ 0.766: spread_variance, variance_scale). Only rings ring % 2 == 0 were read; leave-one-out scores every ring, so the clean hold-out is the rings with ring % 2 != 0 (data.loo_rings).
defaults:
  - gp_robust
  - _self_
prior:
  s: 30
kernel:
  k_p_rows: 100
  k_p: 16
  k_i: 0.01
  outputscale: 0.25
noise_std: 0.3
context: 8
spread_variance: 0
variance_scale: 9.40394
prior_variance_scale: 9.40394
