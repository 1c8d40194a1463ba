# The learned free-space head (fusionnet.fsd.head.FSDModule).
enabled: true
inputs: [grey, depth, logvar]          # fusionnet-train: the input set of the one head trained
ablation:                              # fusionnet-eval: one head per input set
  - [grey]
  - [depth]
  - [depth, logvar]
  - [grey, depth, logvar]
width: 16
batch_size: 8
crop: 128                              # random training crops (px); null = full frames
val_stride: 3
optimizer:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 0.002
