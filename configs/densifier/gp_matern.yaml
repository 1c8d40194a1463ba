# Ablation: Matern-5/2 over the same (row, col, grey) distance.
defaults:
  - gp
  - override kernel: matern52
  - _self_
