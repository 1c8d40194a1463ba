# The learned free-space head (fusionnet.fsd.head.FSDModule).
enabled: true
densifier: gp                          # configs/densifier/<name> whose depth and variance the heads take
cache_densified: true                  # keep that densifier's outputs on the training / validation frames across runs
cache_dir: ${paths.root_dir}/outputs/densified   # (keyed by code, settings and input; shared with eval.cache_dir)
inputs: [grey, depth, logvar]          # fusionnet-train: the input set of the one head trained
ablation:                              # fusionnet-eval: one head per input set
  - [grey]
  - [depth]
  - [depth, logvar]
  - [grey, depth, logvar]
width: 16
batch_size: 8
crop: 128                              # random training crops (px); null = full frames
val_stride: 3                          # validation: every val_stride-th test frame
module:
  _target_: fusionnet.fsd.head.FSDModule
  _convert_: all
  inputs: ${model.inputs}
  width: ${model.width}
  optimizer:
    _target_: torch.optim.Adam
    _partial_: true
    lr: 0.002
