# The paper's kernel: spatial closeness x grey-level similarity (SPEC §3). K_p in px^2, K_I in grey^2,
# outputscale sigma_f^2 in m^2. Values: type-II ML on the 16-beam input of KITTI object frame 000000.
_target_: fusionnet.densify.SpatialGreyKernel
k_p: 22.4
k_i: 0.00144
outputscale: 3.06
