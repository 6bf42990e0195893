"""fhgraph: the fundamental matrix and plane homographies estimated jointly in a GTSAM factor graph.

Every H_k is compatible with F by construction (H_k^T F skew-symmetric): F = [e2]_x A_F and
H_k = A_F - e2 v_k^T (Chen and Suter, IEEE T-RO 2009).

The names below are imported on first use (PEP 562), so that ``import fhgraph.geometry`` (the
pure-numpy core) loads neither gtsam nor OpenCV.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

#: public name -> the module that defines it
_EXPORTS = {
    "DegenerateError": ".errors",
    "EpipolePrior": ".priors",
    "GrossOutlierWarning": ".api",
    "HomographyPrior": ".priors",
    "HomographyResult": ".results",
    "PlaneDetectionOptions": ".detection",
    "RobustLoss": ".robust",
    "SolverOptions": ".options",
    "Status": ".results",
    "TwoViewResult": ".results",
    "ViewGraph": ".viewgraph",
    "ViewGraphResult": ".viewgraph",
    "estimate": ".api",
    "estimate_homography": ".refine",
    "estimate_many": ".batch",
    "match": ".matching",
    "detect_planes": ".front_end",
    "verify_labels": ".verify",
}
_MODULES = ("datasets", "geometry", "metrics", "simulate")

__all__ = sorted(_EXPORTS) + list(_MODULES)


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    elif name in _MODULES:
        value = importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module 'fhgraph' has no attribute {name!r}")
    globals()[name] = value  # later look-ups find it directly
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
