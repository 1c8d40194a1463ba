# Anisotropic variant: the anisotropic kernel with its own fitted noise (KITTI 000000, 16 beams).
defaults:
  - gp
  - override kernel: anisotropic
  - _self_
likelihood:
  noise_std: 0.083
