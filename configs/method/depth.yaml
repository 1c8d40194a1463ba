# SPEC §4 item 1: free where the fused depth puts the pixel on the floor; one row per densifier.
# (keyed by the file name: the group is multi-select, method=[a,b] picks several)
depth:
  _target_: fusionnet.eval.methods.FreeFromDepth
  tau: ${fsd.tau}
