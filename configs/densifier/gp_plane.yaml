# GP with a plane prior mean fitted per context window (answers the paper's floor limitation;
# it extrapolates badly across depth edges on KITTI, see README).
defaults:
  - gp
  - override mean: plane
  - _self_
