"""The robust front end with F refined by the refinement layer: what ``fhgraph.detect_planes`` is.

:mod:`fhgraph.detection` never imports GTSAM; its robust F (OpenCV's USAC) is refined on its inliers
only when a ``refine_F`` callable is passed. This module binds :func:`refine_F`, the Sampson LM of
``fhgraph.estimate(..., method="separate")`` (:func:`fhgraph.refine.estimate_labelled`), so that :func:`detect_planes` and :func:`robust_sigma`
here refine F for ``PlaneDetectionOptions.F_refinement_rounds`` rounds.
"""

from __future__ import annotations

import numpy as np

from . import detection as det
from .options import SolverOptions
from .refine import estimate_F_only

__all__ = ["detect_planes", "refine_F", "robust_sigma"]


def refine_F(x1, x2, F0=None) -> np.ndarray:
    """F (3, 3) in pixels by Sampson LM on all the matches x1, x2 (N, 2) (``fhgraph.estimate`` with
    ``method="separate"`` and no planes), from F0 (3, 3) when given (else from the 8-point F). Raises
    ValueError (DegenerateError included) when it cannot."""
    # estimate_labelled(..., degeneracy_test=False).F: a refit of the robust F (the estimate tests
    # planarity), without the residuals and costs of a full result
    return estimate_F_only(x1, x2, F0, SolverOptions())


def detect_planes(x1, x2, *, sigma=1.0, F=None, min_points: int = 8, max_planes: int | None = None,
                  confidence: float = 0.999, level: float = 0.99, rng=None, options=None, noise=None) -> np.ndarray:
    """Find the scene planes seen by two views: one plane label per match.

    :func:`fhgraph.detection.detect_planes` (see there for the steps, arguments and labels) with its
    robust F refined by :func:`refine_F`.
    """
    return det.detect_planes(x1, x2, sigma=sigma, F=F, min_points=min_points, max_planes=max_planes,
                             confidence=confidence, level=level, rng=rng, options=options, refine_F=refine_F,
                             noise=noise)


def robust_sigma(x1, x2, *, level: float = 0.99, detection=None, return_F: bool = False):
    """:func:`fhgraph.detection.robust_sigma` with its robust F refined by :func:`refine_F`."""
    return det.robust_sigma(x1, x2, level=level, detection=detection, refine_F=refine_F, return_F=return_F)
