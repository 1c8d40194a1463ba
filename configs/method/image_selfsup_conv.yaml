# SPEC §4 item 9 with the online FCN (fusionnet.fsd.conv_detector; row image_selfsup_conv; the row image_selfsup uses ogm.online.image_model): trained online on LiDAR labels of earlier frames (no ground truth).
# (keyed by the file name: the group is multi-select, method=[a,b] picks several)
image_selfsup_conv:
  _target_: fusionnet.eval.online_methods.SelfSupervisedImage
  row: image_selfsup_conv
  online: ${ogm.online}     # the shared online settings (configs/ogm/default.yaml)
  blind_range: ${ogm.blind_range}
  image_model: conv        # this row's detector, whatever ogm.online.image_model says
