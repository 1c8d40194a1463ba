# Levin et al.'s colorization fill as used to complete NYU Depth v2 (a peer of the GP; no variance):
# each pixel without data is the grey-affinity-weighted mean of its 3x3 neighbours, one sparse solve.
_target_: fusionnet.densify.ColorizationDensifier
min_var: 2.0e-6
