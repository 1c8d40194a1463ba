# SPEC §4 item 10: per-pixel log-odds fusion of the memory, the online image detector and the GP depth rule (weights fitted on the training rendering).
# (keyed by the file name: the group is multi-select, method=[a,b] picks several)
fusion_probabilistic:
  _target_: fusionnet.eval.online_methods.ProbabilisticFusion
  online: ${ogm.online}     # the shared online settings (configs/ogm/default.yaml)
  blind_range: ${ogm.blind_range}
  densifier: gp         # the depth source (its predictive variance enters P(|h| < tau))
  tau: ${fsd.tau}
  threshold: 0.5
