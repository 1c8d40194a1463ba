# Joint bilateral normalised convolution (a peer of the GP; no variance): spatial x grey-level
# Gaussian weights of the returns in a square window; windows without data take the nearest return.
_target_: fusionnet.densify.JointBilateralDensifier
window: 15
sigma_s: 4.0
sigma_r: 0.1
