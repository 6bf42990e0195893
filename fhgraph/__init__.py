"""fhgraph: the fundamental matrix and plane homographies estimated jointly in a GTSAM factor graph.

Every H_k is compatible with F by construction (H_k^T F skew-symmetric): F = [e2]_x A_F and
H_k = A_F - e2 v_k^T (Chen and Suter, IEEE T-RO 2009).
"""

from . import datasets, geometry, metrics, simulate
from ._errors import DegenerateError
from ._estimate import estimate
from .batch import estimate_many
from ._homography import HomographyResult, estimate_homography
from ._solve import Status
from .options import SolverOptions
from .detection import PlaneDetectionOptions
from .front_end import detect_planes
from .priors import EpipolePrior, HomographyPrior
from .result import TwoViewResult
from .robust import RobustLoss
from .verify import verify_labels
from .viewgraph import ViewGraph, ViewGraphResult

__version__ = "0.1.0"

__all__ = [
    "DegenerateError",
    "EpipolePrior",
    "HomographyPrior",
    "HomographyResult",
    "PlaneDetectionOptions",
    "RobustLoss",
    "SolverOptions",
    "Status",
    "TwoViewResult",
    "ViewGraph",
    "ViewGraphResult",
    "estimate",
    "estimate_homography",
    "estimate_many",
    "detect_planes",
    "verify_labels",
    "datasets",
    "geometry",
    "metrics",
    "simulate",
]
