# The paper's densifier: exact GP per 16x16 patch with a kernel from densifier/kernel/
# (default spatial x grey). Ablate the kernel with densifier/kernel=<spatial|matern52|anisotropic>.
# sigma_n in m; the kernel's values were fitted with GPDensifier.fit (see README "Densification").
defaults:
  - kernel: spatial_grey
  - _self_
_target_: fusionnet.densify.GPDensifier
noise_std: 0.06
noise_floor: 0.03
patch_size: 16
context: 8
mean: constant
chunk_size: 128
clamp_to_window: true   # each patch's mean stays within its window's data range (no negative / far overshoot)
