# Nearest LiDAR pixel (exact Euclidean distance transform).
_target_: fusionnet.densify.NearestDensifier
