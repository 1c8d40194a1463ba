# The beam hold-out task of the real-data configs (fusionnet.eval.holdout.HoldoutEvaluation): every
# setting it reads, named once here and checked when it is built (before any frame is read).
_target_: fusionnet.eval.holdout.HoldoutEvaluation
name: ${data.name}
protocol:                                         # fusionnet.data.holdout: KeepEvery | LeaveOneOut | Blocks
  _target_: fusionnet.data.holdout.holdout_protocol
  protocol: ${oc.select:data.protocol,every}      # every | leave_one_out
  holdout: ${oc.select:data.holdout,auto}
  keep_every: ${data.keep_every}
  ring_offset: ${oc.select:data.ring_offset,0}
  loo_rings: ${oc.select:data.loo_rings,null}
  block: ${oc.select:data.block,32}
holdout: ${oc.select:data.holdout,auto}           # rings | elevation_bands | blocks | auto
bands: ${oc.select:data.bands,16}                 # elevation_bands: how many
sensor_gp: ${oc.select:data.sensor_gp,null}
fit_iters: ${eval.fit_iters}
fill_rows: ${eval.fill_rows}
figures: ${eval.figures}
figure_densifier: ${eval.figure_densifier}
intervals:
  _target_: fusionnet.eval.holdout.task.IntervalSettings
  calibration: ${eval.interval_calibration}
  sectors: ${eval.interval_sectors}
  block: ${eval.interval_block}
  range_power: ${eval.interval_range_power}
  adaptive: ${eval.interval_adaptive}
  file: ${eval.intervals_file}
