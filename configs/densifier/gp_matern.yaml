# Ablation: Matern-5/2 over the same (row, col, grey) distance.
defaults:
  - gp
  - _self_
kernel:
  _target_: fusionnet.densify.Matern52Kernel
