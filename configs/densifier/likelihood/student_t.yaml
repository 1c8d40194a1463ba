# Heavy-tailed (Student-t) observation noise by reweighting on leave-one-out residuals: a return
# through a gap or a mixed pixel no longer drags its window.
_target_: fusionnet.densify.StudentTLikelihood
noise_std: 0.3
noise_floor: 0.03
nu: 4.0
irls_iters: 2
