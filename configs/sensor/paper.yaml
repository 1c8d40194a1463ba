# The paper's rig (SPEC §1): VLP-16 at H_L, 360Fly camera at H_C, offsets dx forward, dy left.
h_c: 0.55
h_l: 0.61
dx: 0.50
dy: 0.07
lidar: vlp16
