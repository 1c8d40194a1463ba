# SPEC §4 item 8: the LiDAR memory (last ogm.online.memory.window seconds of sweeps, ego-motion compensated, decaying).
# (keyed by the file name: the group is multi-select, method=[a,b] picks several)
lidar_memory:
  _target_: fusionnet.eval.online_methods.LidarMemoryMethod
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
