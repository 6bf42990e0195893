"""Pure-numpy two-view geometry core of fhgraph (never imports gtsam or cv2).

Normalization, the linear estimators (NORM), Sampson residuals with analytic Jacobians, the reduced
and full compatible parameterizations with Algorithm 1, and camera-based ground truth.
"""

from .cameras import camera_centre, fundamental_from_cameras, homography_from_plane, project
from .linear import dlt_homography, eight_point, enforce_rank2
from .normalization import (
    common_scale_transforms,
    hartley_transform,
    normalize_matrix,
    normalize_vector,
    to_homogeneous,
)
from .parameterization import (
    algorithm1,
    embed_R,
    fit_v,
    full_F,
    full_H,
    full_jacobians,
    left_null_vector,
    R_from_F,
    reduced_F,
    reduced_H,
    reduced_jacobians,
    reduced_to_full,
    skew,
)
from .sampson import epipolar_residuals, homography_residuals, sampson_F, sampson_H

__all__ = [
    "algorithm1",
    "camera_centre",
    "common_scale_transforms",
    "dlt_homography",
    "eight_point",
    "embed_R",
    "enforce_rank2",
    "epipolar_residuals",
    "fit_v",
    "full_F",
    "full_H",
    "full_jacobians",
    "fundamental_from_cameras",
    "hartley_transform",
    "homography_from_plane",
    "homography_residuals",
    "left_null_vector",
    "normalize_matrix",
    "normalize_vector",
    "project",
    "R_from_F",
    "reduced_F",
    "reduced_H",
    "reduced_jacobians",
    "reduced_to_full",
    "sampson_F",
    "sampson_H",
    "skew",
    "to_homogeneous",
]
