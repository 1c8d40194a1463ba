# Fitted by: python scripts/fit_gp.py --data kitti_object --base gp_fill_log --out configs/densifier/gp_kitti.yaml
# ML-II on the input rings (1 in 4) of 3 frames; variance calibrated on a hold-out
# inside them (inner ±1σ coverage 0.378 -> 0.682). The scored rings were never used.
defaults:
  - gp_fill_log
  - _self_
kernel:
  k_p: 42.9181
  outputscale: 0.012155
  k_i: 0.188883
noise_std: 0.00715381
variance_scale: 2.8923
