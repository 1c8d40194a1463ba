# IP-Basic fast fill (Ku et al. 2018).
_target_: fusionnet.densify.MorphologicalDensifier
max_depth: null      # the inversion depth; null sizes it to the data (max(100, 1.01 max + 1) m)
extrapolate: true
