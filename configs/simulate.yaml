# fusionnet-simulate: render a built-in scenario (SPEC §5) into a sequence folder.
defaults:
  - paths: default
  - sensor: paper
  - _self_

scenario: 1          # 1-6, or "all"
out: outputs/sequences/scenario${scenario}
frames: null         # null: every LiDAR sweep (5 Hz over ~11 s); N: N sweeps evenly spaced
seed: 0
width: 1024
height: 512
dropout: 0.01        # probability of losing a LiDAR return
lost_beam: null      # ring index of a dead laser (the paper's Fig. 9), or null
progress: true       # false: no progress bar even on a terminal (as FUSIONNET_PROGRESS=off)
overwrite: false     # replace an existing non-empty output folder (it is replaced whole, atomically)

hydra:
  run:
    dir: outputs/hydra/simulate/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
