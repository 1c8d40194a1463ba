# SPEC §4 item 2: HOG + RBF-SVM on the image alone.
# (keyed by the file name: the group is multi-select, method=[a,b] picks several)
image:
  _target_: fusionnet.eval.methods.ImageDetector
  threshold: 0.5
