# Ablation: spatial closeness only (the grey-level factor switched off).
_target_: fusionnet.densify.SpatialKernel
k_p: 22.4
outputscale: 3.06
