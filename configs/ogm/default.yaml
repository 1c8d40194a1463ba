# Occupancy grids (SPEC §4): 0.1 m cells over 20 m x 20 m around the robot.
resolution: 0.1
size: 20.0
obstacle_height: 0.10   # a LiDAR return higher than this above the floor occupies its cell
image_weight: 0.3       # image confidence outside the blind spot where the LiDAR saw something
image_probabilities: true  # uncertainty-aware fusion uses the image detector's probabilities (log-odds)
image_source: svm       # the fusions' image evidence: svm (HOG + SVM, the paper) or a head (head:grey)
image_source_alt: head:grey   # the *_head fusion rows (method=fusion_*_head): a second image source
spec:                   # the grid geometry as an object (the grid methods take resolution/size directly)
  _target_: fusionnet.ogm.GridSpec
  resolution: ${ogm.resolution}
  size: ${ogm.size}
