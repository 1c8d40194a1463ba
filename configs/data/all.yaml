# The six built-in scenarios (SPEC §5), simulated on first use and cached.
# Train/test: every scenario is rendered twice; train_seed frames train the SVM and the heads,
# test_seed frames (different textures, noise, vibration, dropouts) are scored. Never mixed.
defaults:
  - /task/scenarios@task
  - _self_
scenarios: [1, 2, 3, 4, 5, 6]      # the scored ones (test rendering)
train_scenarios: [1, 2, 3, 4, 5, 6]  # whose training renderings train the detectors and the fusion: every
                                     # evaluation (whichever scenarios it scores) shares one trained set
frames: 12           # LiDAR sweeps per scenario and rendering, evenly spaced over the drive (null = all 54)
width: 512
height: 256
train_seed: 1
test_seed: 0
head_train_seeds: [2]  # further training renderings for the learned heads (the SVM uses train_seed)
val_seed: 3            # the heads' validation rendering (model selection by val/loss); never the test one
cache_dir: ${paths.root_dir}/outputs/sequences
scenes:   # fusionnet.data.ScenarioScenes: the renderings the evaluation, the fusion fit and the detectors read
  _target_: fusionnet.data.ScenarioScenes
  scenarios: ${data.scenarios}
  train_scenarios: ${data.train_scenarios}
  cache_dir: ${data.cache_dir}
  frames: ${data.frames}
  width: ${data.width}
  height: ${data.height}
  train_seed: ${data.train_seed}
  test_seed: ${data.test_seed}
  rig: {h_c: "${sensor.h_c}", h_l: "${sensor.h_l}", dx: "${sensor.dx}", dy: "${sensor.dy}"}
datamodule:   # fusionnet.data.ScenarioDataModule: the learned heads' training frames of those scenes
  _target_: fusionnet.data.ScenarioDataModule
  scenes: ${data.scenes}
  batch_size: ${model.batch_size}
  crop: ${model.crop}
  val_stride: ${model.val_stride}
  seed: ${seed}
  extra_train_seeds: ${data.head_train_seeds}
  val_seed: ${data.val_seed}
source:   # fusionnet.data.sources.ScenarioSource: every frame of the test rendering (fusionnet-densify)
  _target_: fusionnet.data.sources.ScenarioSource
  scenes: ${data.scenes}
  scenarios: ${data.scenarios}
  seed: ${data.test_seed}
