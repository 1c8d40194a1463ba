# Fitted by: fusionnet-fit data=nuscenes base=gp_robust objective=holdout '+grid.context=[8,24]' out=configs/densifier/gp_nuscenes.yaml
# Grid of 256 settings scored on the scale-matched hold-out inside the input rings (1 in 2)
# of 1 frames (pooled RMSE 6.111 m); intervals calibrated there (±1σ 0.683,
# ±2σ 0.834: variance_factors.spread, variance_factors.scale). The scored rings were never used.
defaults:
  - gp_robust
  - _self_
mean:
  prior:
    s: 1000
kernel:
  k_p_rows: 400
  k_p: 16
  k_i: 0.01
  outputscale: 1
context: 24
likelihood:
  noise_std: 0.3
variance_factors:
  spread: 30
  scale: 0.807052
  prior_scale: 5.00946
