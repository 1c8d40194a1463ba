# SPEC §4 item 9: the image detector trained online on LiDAR labels of earlier frames (no ground truth).
# (keyed by the file name: the group is multi-select, method=[a,b] picks several)
image_selfsup:
  _target_: fusionnet.eval.online_methods.SelfSupervisedImage
  online: ${ogm.online}     # the shared online settings (configs/ogm/default.yaml)
  blind_range: ${ogm.blind_range}
