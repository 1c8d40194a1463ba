# Fitted by: fusionnet-fit data=kitti_object base=gp_robust objective=holdout '+grid.likelihood.irls_iters=[1,2,4]' out=configs/densifier/gp_kitti.yaml
# Grid of 384 settings scored on the scale-matched hold-out inside the input rings (1 in 4)
# of 3 frames (pooled RMSE 2.915 m); intervals calibrated there (±1σ 0.683,
# ±2σ 0.894: variance_factors.spread, variance_factors.scale). The scored rings were never used.
defaults:
  - gp_robust
  - _self_
mean:
  prior:
    s: 300
kernel:
  k_p_rows: 400
  k_p: 64
  k_i: 0.1
  outputscale: 1
likelihood:
  noise_std: 0.3
  irls_iters: 4
variance_factors:
  spread: 3
  scale: 0.381383
  prior_scale: 0.655657
