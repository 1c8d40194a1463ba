# fusionnet-eval: every method on the six scenarios (SPEC §4-5). Examples:
#   fusionnet-eval                                   # everything, default settings
#   fusionnet-eval experiment=quick                  # few small frames (CI)
#   fusionnet-eval -m data=scenario1,scenario3 densifier=gp,dct
defaults:
  - _self_
  - paths: default
  - data: all
  - densifier: null        # choose one (densifier=gp); null = every one in `densifiers`
  - sensor: paper
  - fsd: default
  - ogm: default
  - model: fsd_head
  - trainer: default
  - logger: csv
  - experiment: null

densifiers: [gp, dct, cp, morphological, nearest]
seed: 0
threads: 2
eval:
  max_depth: 30.0          # depth metrics on pixels with ground truth below this (m)
  figures: true
  motion: true             # LiDAR accumulation spread table (paper §4.4.1)
  motion_scenario: 4
  fit_iters: 0             # real data: >0 fits the GP per frame on its input rings (type-II ML) first

hydra:
  run:
    dir: outputs/eval/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/eval-multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  job:
    chdir: false
