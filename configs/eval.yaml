# fusionnet-eval: every method on the six scenarios (SPEC §4-5). Examples:
#   fusionnet-eval                                   # everything, default settings
#   fusionnet-eval experiment=quick                  # few small frames (CI)
#   fusionnet-eval -m data=scenario1,scenario3 densifier=gp,dct
#   fusionnet-eval 'method=[lidar,fusion_uncertainty]' densifier=gp
defaults:
  - _self_
  - paths: default
  - data: all
  - densifier: null        # choose one (densifier=gp); null = every one in `densifiers`
  - method: [depth, depth_uncertain, image, lidar, lidar_memory, image_selfsup, fusion_conservative, fusion_uncertainty, fusion_probabilistic, fusion_conservative_head, fusion_uncertainty_head, heads]
  - sensor: paper
  - fsd: default
  - ogm: default
  - model: fsd_head
  - trainer: default
  - logger: csv
  - experiment: null

densifiers: [gp, dct, cp, morphological, nearest, guided]
densifier_name: null       # the row name of a densifier given as a node (default: its config file's name)
seed: 0
threads: auto  # torch threads: auto = the idle CPUs at start-up (at least 1), or a number; results do not depend on it
keep_freed_memory: true  # glibc: freed memory stays in the process for reuse (no page faults on every large temporary; fusionnet.threads.keep_freed_memory)
eval:
  max_depth: 30.0          # depth metrics on pixels with ground truth below this (m)
  regions: [image, blind_spot, lidar_band, beyond]   # scores per region (fusionnet.eval.regions)
  figures: true
  figure_densifier: null   # the densifier of Fig. 9 / the real-data figures (null: the first evaluated; real data: its sensor_gp)
  figure_methods: [depth, image, lidar, fusion_uncertainty, fusion_probabilistic, heads]   # Fig. 11 panels: first row of each
  motion: true             # LiDAR accumulation spread table (paper §4.4.1)
  motion_scenario: 4
  cache_densified: [cp, dct, gp]   # densifiers whose outputs are kept across runs (keyed by code, settings and input; ~1 MB a frame)
  cache_dir: ${paths.root_dir}/outputs/densified
  fit_iters: 0             # real data: >0 fits the GP per frame on its input rings (type-II ML) first
  fill_rows: false         # real data: also score each fill-mean GP's fill alone (rows <name>:fill): what the GP adds to its mean
  interval_calibration: auto    # real data: Student-t intervals fitted on scored returns the row does not score: frame = rows <name>:xcal, each frame's from the other frames' (>= 2 frames); sector = rows <name>:scal, each image column sector's from the other sectors'; auto = frame with >= 2 frames, else sector; none
  interval_sectors: 8
  interval_block: 1             # frame calibration: frames per left-out block (consecutive sweeps of a drive are near-duplicates: use e.g. 5)
  interval_range_power: 1.0   # calibrated rows: sd x max(depth, 1 m)^power before fitting (1: errors proportional to range; 0: the densifier's sd)
  interval_adaptive: true  # keep-every protocols: divide each frame's standardised errors by its input-only reference scale (calibration.input_reference_scale) before pooling frames
  intervals_file: null     # real data: a run's intervals.json (Student-t intervals fitted on all its frames): rows <name>:tcal scored with them
  detectors:               # the trained SVM and heads (fusionnet.cli.training)
    cache_dir: ${paths.root_dir}/outputs/detectors
    reuse: true            # load a cached training with the same settings and data instead of retraining
    pretrained: true       # use the package's detectors and fusion weights when they were trained with exactly these settings and data (same key); false trains them
    dir: null              # or load them from this folder (svm.npz, heads/<inputs>.ckpt)

hydra:
  run:
    dir: outputs/eval/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/eval-multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  job:
    chdir: false
