# IP-Basic fast fill (Ku et al. 2018).
_target_: fusionnet.densify.MorphologicalDensifier
max_depth: 100.0
extrapolate: true
