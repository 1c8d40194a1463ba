# The paper's densifier: exact GP per 16x16 patch, kernel = spatial closeness x grey similarity.
# Hyperparameters: type-II ML fit on the 16-beam input of KITTI object frame 000000
# (GPDensifier.fit; see README "Densification"). K_p in px^2, K_I in grey^2, sigma_f^2 in m^2.
_target_: fusionnet.densify.GPDensifier
kernel:
  _target_: fusionnet.densify.SpatialGreyKernel
  k_p: 22.4
  k_i: 0.00144
  outputscale: 3.06
noise_std: 0.06
noise_floor: 0.03
patch_size: 16
context: 8
mean: constant
chunk_size: 32
