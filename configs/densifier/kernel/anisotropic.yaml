# Rows and columns get their own spatial width (LiDAR rings are sparse vertically and dense
# horizontally). Type-II ML fit on KITTI object frame 000000, 16 beams.
_target_: fusionnet.densify.SpatialGreyKernel
k_p_rows: 67.8
k_p: 22.8
k_i: 0.000295
outputscale: 2.82
