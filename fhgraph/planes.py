"""Old import path; see fhgraph.detection (and fhgraph.verify for verify_labels)."""

from .detection import PlaneDetectionOptions, compatible_homography, inlier_thresholds
from .front_end import detect_planes
from .verify import verify_labels

__all__ = [
    "PlaneDetectionOptions",
    "compatible_homography",
    "detect_planes",
    "inlier_thresholds",
    "verify_labels",
]
