"""Plane detection from two-view matches: the robust front end (numpy, OpenCV, PyMaxflow; never GTSAM)."""

from .compatible import compatible_homography
from .labelling import energy_assignment, neighbour_graph
from .options import F_METHODS, REFITS, PlaneDetectionOptions
from .ransac import detect_planes
from .robust_f import robust_F
from .scale import assignment_scores, robust_sigma
from .subsample import stratified_subsample
from .tolerance import NO_PLANE, OUTLIER, plane_cores, plane_tolerances
from .thresholds import chi2_quantile, inlier_thresholds

__all__ = [
    "F_METHODS",
    "NO_PLANE",
    "OUTLIER",
    "PlaneDetectionOptions",
    "REFITS",
    "assignment_scores",
    "chi2_quantile",
    "compatible_homography",
    "detect_planes",
    "energy_assignment",
    "inlier_thresholds",
    "neighbour_graph",
    "plane_cores",
    "plane_tolerances",
    "robust_F",
    "robust_sigma",
    "stratified_subsample",
]
