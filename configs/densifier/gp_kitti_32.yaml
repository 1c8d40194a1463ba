# Fitted by: fusionnet-fit data=kitti_object base=gp_robust objective=holdout data.keep_every=2 out=configs/densifier/gp_kitti_32.yaml
# Grid of 128 settings scored on the scale-matched hold-out inside the input rings (1 in 2)
# of 3 frames (pooled RMSE 2.233 m); intervals calibrated there (±1σ 0.683,
# ±2σ 0.864: variance_factors.spread, variance_factors.scale). The scored rings were never used.
defaults:
  - gp_robust
  - _self_
mean:
  prior:
    s: 100
kernel:
  k_p_rows: 100
  k_p: 64
  k_i: 0.1
  outputscale: 1
likelihood:
  noise_std: 1
variance_factors:
  spread: 10
  scale: 0.0179528
  prior_scale: 0.0179528
