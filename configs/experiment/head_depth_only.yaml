# @package _global_
# Input ablation: the head sees the fused depth only.
model:
  inputs: [depth]
