# Uncertainty-aware depth rule P(|h| < tau) > p_free; one row per densifier that returns a variance.
# (keyed by the file name: the group is multi-select, method=[a,b] picks several)
depth_uncertain:
  _target_: fusionnet.eval.methods.FreeFromDepthUncertain
  tau: ${fsd.tau}
  p_free: ${fsd.p_free}
