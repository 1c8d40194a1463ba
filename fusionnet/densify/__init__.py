"""Resolution matching: the batched exact-GP densifier and baselines (SPEC §3)."""

from fusionnet.densify.colorization import (
    ColorizationDensifier,
    JointBilateralDensifier,
    colorization_fill,
    joint_bilateral_fill,
)
from fusionnet.densify.contract import Densified
from fusionnet.densify.cp_completion import CPDensifier, cp_reconstruct, cp_wopt
from fusionnet.densify.dct import dct, dct2, idct, idct2
from fusionnet.densify.dct_smoothing import DCTDensifier, smoothn
from fusionnet.densify.exact_gp import SolveStats, gp_log_marginal_likelihood, gp_posterior, robust_cholesky
from fusionnet.densify.gp_densifier import GPDensifier, gp_fill
from fusionnet.densify.gp_parts import (
    ConstantMean,
    FillMean,
    GaussianLikelihood,
    PlaneMean,
    PriorMean,
    StudentTLikelihood,
    VarianceFactors,
    ZeroMean,
)
from fusionnet.densify.guided import GuidedDensifier, box_mean, guided_fill, guided_filter
from fusionnet.densify.kernels import (
    Kernel,
    Matern52Kernel,
    SpatialGreyKernel,
    SpatialKernel,
    grid_cross_covariance,
    rbf_ard,
)
from fusionnet.densify.morphological import MorphologicalDensifier, ip_basic_fill
from fusionnet.densify.nearest import NearestDensifier, nearest_fill

__all__ = [
    "ColorizationDensifier",
    "JointBilateralDensifier",
    "colorization_fill",
    "joint_bilateral_fill",
    "CPDensifier",
    "DCTDensifier",
    "GuidedDensifier",
    "box_mean",
    "guided_fill",
    "guided_filter",
    "MorphologicalDensifier",
    "NearestDensifier",
    "cp_reconstruct",
    "cp_wopt",
    "dct",
    "dct2",
    "idct",
    "idct2",
    "ip_basic_fill",
    "nearest_fill",
    "smoothn",
    "Densified",
    "GPDensifier",
    "gp_fill",
    "ConstantMean",
    "FillMean",
    "GaussianLikelihood",
    "PlaneMean",
    "PriorMean",
    "StudentTLikelihood",
    "VarianceFactors",
    "ZeroMean",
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
