# The paper's Gaussian observation noise; sigma_n in m (log units with log_depth), never below the floor.
_target_: fusionnet.densify.GaussianLikelihood
noise_std: 0.06
noise_floor: 0.03
