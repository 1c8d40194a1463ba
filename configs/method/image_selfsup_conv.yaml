# SPEC §4 item 9 with the online FCN (fusionnet.fsd.conv_detector; row image_selfsup_conv; the row image_selfsup uses ogm.online.image_model): trained online on LiDAR labels of earlier frames (no ground truth).
# (keyed by the file name: the group is multi-select, method=[a,b] picks several)
image_selfsup_conv:
  _target_: fusionnet.eval.online_methods.SelfSupervisedImage
  row: image_selfsup_conv
  resolution: ${ogm.online.resolution}
  size: ${ogm.online.size}
  memory: ${ogm.online.memory}
  selfsup: ${ogm.online.selfsup}
  label_free: ${ogm.online.label_free}
  label_occupied: ${ogm.online.label_occupied}
  label_confirm: ${ogm.online.label_confirm}
  blind_range: ${ogm.blind_range}
  image_model: conv
  conv: ${ogm.online.conv}
  stream: ${ogm.online.stream}
