"""Resolution matching: the batched exact-GP densifier and baselines (SPEC §3)."""

from fusionnet.densify.exact_gp import SolveStats, gp_log_marginal_likelihood, gp_posterior, robust_cholesky
from fusionnet.densify.gp_densifier import DensifyOutput, GPDensifier, grid_cross_covariance
from fusionnet.densify.kernels import KERNELS, Kernel, Matern52Kernel, SpatialGreyKernel, SpatialKernel, rbf_ard

__all__ = [
    "KERNELS",
    "DensifyOutput",
    "GPDensifier",
    "Kernel",
    "Matern52Kernel",
    "SolveStats",
    "SpatialGreyKernel",
    "SpatialKernel",
    "gp_log_marginal_likelihood",
    "gp_posterior",
    "grid_cross_covariance",
    "rbf_ard",
    "robust_cholesky",
]
