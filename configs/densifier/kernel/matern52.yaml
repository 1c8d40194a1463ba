# Ablation: Matern-5/2 over the same (row, col, grey) distance as spatial_grey.
_target_: fusionnet.densify.Matern52Kernel
k_p: 22.4
k_i: 0.00144
outputscale: 3.06
