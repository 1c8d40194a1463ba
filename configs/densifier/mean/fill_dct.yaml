# A dense fill by robust DCT smoothing at 1/4 resolution: the GP models its residual and, far from
# data, returns the fill (no patch seams, no reversion to a window constant).
_target_: fusionnet.densify.FillMean
prior:
  _target_: fusionnet.densify.DCTDensifier
  s: 100.0
  factor: 4
  robust: true
