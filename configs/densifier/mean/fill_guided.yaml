# A dense fill by the guided filter (grey image as guide): the GP models its residual.
_target_: fusionnet.densify.FillMean
prior:
  _target_: fusionnet.densify.GuidedDensifier
  window: 31
  eps: 0.01
