# @package _global_
# Input ablation: fused depth and its log-variance.
model:
  inputs: [depth, logvar]
