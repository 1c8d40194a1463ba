# Robust DCT smoothing (Garcia 2010). s in Garcia's convention; s: null selects it by GCV.
_target_: fusionnet.densify.DCTDensifier
s: 10.0
robust: true
max_iter: 100
tol: 0.001
