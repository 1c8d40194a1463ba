# SPEC §4 item 8: the LiDAR memory (last ogm.online.memory.window seconds of sweeps, ego-motion compensated, decaying).
# (keyed by the file name: the group is multi-select, method=[a,b] picks several)
lidar_memory:
  _target_: fusionnet.eval.online_methods.LidarMemoryMethod
  online: ${ogm.online}     # the shared online settings (configs/ogm/default.yaml)
  blind_range: ${ogm.blind_range}
