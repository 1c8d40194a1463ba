# SPEC §4 item 5: free only where both the LiDAR grid and the image grid say free.
# (keyed by the file name: the group is multi-select, method=[a,b] picks several)
fusion_conservative:
  _target_: fusionnet.eval.methods.ConservativeFusion
  resolution: ${ogm.resolution}
  size: ${ogm.size}
  obstacle_height: ${ogm.obstacle_height}
  image_source: ${ogm.image_source}
