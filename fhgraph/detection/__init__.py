"""Plane detection from two-view matches: the robust front end (numpy, scipy, OpenCV; never GTSAM)."""

from .compatible import compatible_homography
from .labelling import energy_assignment
from .options import F_METHODS, REFITS, PlaneDetectionOptions
from .ransac import detect_planes
from .robust_f import robust_F
from .scale import assignment_scores, robust_sigma
from .thresholds import chi2_quantile, inlier_thresholds

__all__ = [
    "F_METHODS",
    "PlaneDetectionOptions",
    "REFITS",
    "assignment_scores",
    "chi2_quantile",
    "compatible_homography",
    "detect_planes",
    "energy_assignment",
    "inlier_thresholds",
    "robust_F",
    "robust_sigma",
]
