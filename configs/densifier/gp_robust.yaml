# The GP for real LiDAR: the residual of a global smooth fill (robust DCT smoothing at 1/4
# resolution: far from data the GP returns the fill, so no patch seams and no reversion to a window
# constant), with Student-t observation noise (returns through gaps and mixed pixels are down-weighted
# instead of spread over their window). Values here are starting points; per-sensor values are
# selected and the variance calibrated on a hold-out inside the input rings by
#   fusionnet-fit data=kitti_object base=gp_robust objective=holdout out=configs/densifier/gp_kitti.yaml
defaults:
  - gp
  - override mean: fill_dct
  - override likelihood: student_t
  - _self_
context: 8
kernel:            # the values selected for KITTI (gp_kitti.yaml); other sensors: fit them
  k_p: 64.0
  k_p_rows: 400.0
  k_i: 0.1
  outputscale: 1.0
