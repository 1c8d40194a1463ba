# @package _global_
# Input ablation: the head sees the grey image only.
model:
  inputs: [grey]
