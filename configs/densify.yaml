# fusionnet-densify: densify a dataset into <out>/<frame>.npz (float32 depth and variance). Examples:
#   fusionnet-densify data=kitti_object out=outputs/dense/kitti
#   fusionnet-densify data=sequence data.path=<dir> densifier=dct out=<dir>
#   fusionnet-densify data=all out=<dir> trainer.devices=2 trainer.strategy=ddp   # 2 processes
# Resumable: frames written by the same densifier from the same input are skipped, others recomputed.
defaults:
  - _self_
  - paths: default
  - data: kitti_object
  - densifier: gp
  - sensor: paper
  - model: fsd_head
  - trainer: default

out: ???
seed: 0
threads: auto  # torch threads: auto = the idle CPUs at start-up (at least 1), or a number; results do not depend on it
keep_freed_memory: true  # glibc: freed memory stays in the process for reuse (no page faults on every large temporary; fusionnet.threads.keep_freed_memory)
trainer:
  enable_progress_bar: true

hydra:
  run:
    dir: outputs/hydra/densify/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
