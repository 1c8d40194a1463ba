# The paper's rig (SPEC §1), metres: VLP-16 at h_l above the floor, 360Fly camera at h_c, offsets dx
# forward and dy left of the LiDAR. Read by interpolation (${sensor.h_l}, ...) wherever a config needs
# the rig: the simulated scenarios (data.scenes.rig) and fusionnet-simulate.
h_c: 0.55
h_l: 0.61
dx: 0.50
dy: 0.07
