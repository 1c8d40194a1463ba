# fusionnet-fit: fit a GP densifier for a sensor on the *input* rings of its hold-out only (the scored
# rings never reach the fit), and write its config where data.sensor_gp=<name> finds it. Examples:
#   fusionnet-fit data=sequence data.path=<seq> name=gp_mysensor
#   fusionnet-fit data=kitti_object out=configs/densifier/gp_kitti.yaml 'grid.likelihood.irls_iters=[1,2,4]'
#   fusionnet-fit data=vlp16_sample '+grid.context=[8,24]' out=configs/densifier/gp_vlp16.yaml
#   fusionnet-fit data=kitti_object base=gp_fill_log objective=ml2 out=/tmp/gp_kitti_ml2.yaml
# (fusionnet.eval.holdout.fit; Hydra overrides as for every other command)
defaults:
  - _self_
  - paths: default
  - data: kitti_object

base: gp_robust        # the densifier config the fit starts from (configs/densifier/ or the user configs)
name: null             # write <user configs>/densifier/<name>.yaml (found by data.sensor_gp=<name>) ...
out: null              # ... or this YAML path (exactly one of name / out); a JSON report goes beside it
objective: holdout     # holdout: grid search on the inner hold-out of the input rings | scored: the grid on these frames' scored rings (a development set; leave-one-frame-out reported) | ml2: type-II ML of kernel and noise
iters: 120             # ml2: optimiser steps
factor: 2              # row merge factor of the inner split
inner: auto            # auto (leave_one_out for such data, else scale_matched) | scale_matched | leave_one_out
grid:                  # holdout: densifier settings -> values, every combination scored (a new key: +grid.<key>=[...])
  mean: {prior: {s: [30.0, 100.0, 300.0, 1000.0]}}
  kernel: {k_p_rows: [100.0, 400.0], k_p: [16.0, 64.0], k_i: [0.01, 0.1], outputscale: [0.25, 1.0]}
  likelihood: {noise_std: [0.3, 1.0]}
seed: 0
threads: auto  # torch threads: auto = the idle CPUs at start-up (at least 1), or a number; results do not depend on it
keep_freed_memory: true

hydra:
  run:
    dir: outputs/hydra/fit/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
