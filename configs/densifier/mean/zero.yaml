_target_: fusionnet.densify.ZeroMean
