# The paper's densifier: exact GP per 16x16 patch, composed of a kernel (densifier/kernel/, default
# spatial x grey), a prior mean (densifier/mean/, default the window mean), a likelihood
# (densifier/likelihood/, default Gaussian) and the factors on its predictive variance
# (variance_factors). Ablate a part with e.g. densifier/kernel=matern52 or densifier/likelihood=student_t. The kernel's values were fitted with
# GPDensifier.fit (see README "Fit a GP for a new sensor").
defaults:
  - kernel: spatial_grey
  - mean: constant
  - likelihood: gaussian
  - _self_
_target_: fusionnet.densify.GPDensifier
variance_factors:   # factors on the predictive variance (fusionnet-fit fits them on input rings)
  _target_: fusionnet.densify.VarianceFactors
  scale: 1.0
  spread: 0.0
  prior_scale: null
patch_size: 16
context: 8
chunk_size: 128
clamp_to_window: true   # each patch's mean stays within its window's data range (no negative / far overshoot)
max_points: null        # optional cap on training points per window (nearest the patch centre)
log_depth: false        # true (= median) or mean: model log-depth (positive by construction; the output is the log-normal median or mean)
