# SPEC §4 item 3: LiDAR occupancy grid.
# (keyed by the file name: the group is multi-select, method=[a,b] picks several)
lidar:
  _target_: fusionnet.eval.methods.LidarGridMethod
  resolution: ${ogm.resolution}
  size: ${ogm.size}
  obstacle_height: ${ogm.obstacle_height}
