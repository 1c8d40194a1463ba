# SPEC §4 item 10: per-pixel log-odds fusion of the memory, the online image detector and the GP depth rule (weights fitted on the training rendering).
# (keyed by the file name: the group is multi-select, method=[a,b] picks several)
fusion_probabilistic:
  _target_: fusionnet.eval.online_methods.ProbabilisticFusion
  resolution: ${ogm.online.resolution}
  size: ${ogm.online.size}
  memory: ${ogm.online.memory}
  selfsup: ${ogm.online.selfsup}
  label_free: ${ogm.online.label_free}
  label_occupied: ${ogm.online.label_occupied}
  label_confirm: ${ogm.online.label_confirm}
  blind_range: ${ogm.blind_range}
  image_model: ${ogm.online.image_model}
  conv: ${ogm.online.conv}
  stream: ${ogm.online.stream}
  densifier: gp         # the depth source (its predictive variance enters P(|h| < tau))
  tau: ${fsd.tau}
  threshold: 0.5
