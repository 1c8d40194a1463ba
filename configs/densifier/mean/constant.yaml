# The paper's prior mean: each window's data mean.
_target_: fusionnet.densify.ConstantMean
