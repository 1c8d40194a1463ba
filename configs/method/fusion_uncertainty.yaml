# SPEC §4 item 6: uncertainty-aware log-odds fusion (the image decides in the LiDAR's blind spot).
# (keyed by the file name: the group is multi-select, method=[a,b] picks several)
fusion_uncertainty:
  _target_: fusionnet.eval.methods.UncertaintyFusion
  resolution: ${ogm.resolution}
  size: ${ogm.size}
  obstacle_height: ${ogm.obstacle_height}
  image_weight: ${ogm.image_weight}
  image_probabilities: ${ogm.image_probabilities}
  image_source: ${ogm.image_source}
  blind_range: ${ogm.blind_range}
