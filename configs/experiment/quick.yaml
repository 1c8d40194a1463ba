# @package _global_
# A fast end-to-end run of everything (CI): all six scenarios, all methods, few small frames.
data:
  frames: 3            # plus one frame per hazard event (fusionnet.data.sim.hazards)
  width: 256
  height: 128
  head_train_seeds: []
fsd:
  svm:
    n_patches: 300
    train_frames: 8
    detector:
      C: [1.0, 10.0]
      gamma: [1.0]
model:
  width: 8
  ablation:
    - [grey]
    - [grey, depth, logvar]
trainer:
  max_epochs: 2
eval:
  motion: false
