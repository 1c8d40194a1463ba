# Image-guided normalised convolution: guided filter (guide = grey) of the sparse map over that of
# its mask; window 31, eps 1e-2 (squared grey units). Window means by integral images.
_target_: fusionnet.densify.GuidedDensifier
window: 31
eps: 0.01
