# fusionnet-train: train the learned free-space head. Examples:
#   fusionnet-train                                  # grey + depth + log-variance, all scenarios
#   fusionnet-train model.densifier=dct              # the head on another densifier's depth
#   fusionnet-train experiment=head_depth_only
#   fusionnet-train trainer=ddp                      # 2 CPU processes (gloo)
#   fusionnet-train ckpt_path=outputs/train/<run>/checkpoints/last.ckpt   # resume
defaults:
  - paths: default
  - data: all
  - sensor: paper
  - model: fsd_head
  - trainer: default
  - logger: csv
  - _self_
  - experiment: null

data:
  task: null   # training runs no evaluation task (data=all names the scenarios' one)

seed: 0
threads: auto  # torch threads: auto = the idle CPUs at start-up (at least 1), or a number; results do not depend on it
keep_freed_memory: true  # glibc: freed memory stays in the process for reuse (no page faults on every large temporary; fusionnet.threads.keep_freed_memory)
ckpt_path: null

hydra:
  run:
    dir: outputs/train/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
