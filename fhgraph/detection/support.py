"""How matches support a plane hypothesis: the Sampson errors of many homographies at once, and the
spread of a plane's points (a line of points is no plane)."""

from __future__ import annotations

import numpy as np

from ..geometry.sampson import sampson_H_stack

__all__ = ["hypothesis_errors", "spread"]


def hypothesis_errors(H: np.ndarray, X1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Sampson errors (15) (K, n) of K homographies H (K, 3, 3) at n matches, inf where undefined.

    X1 (n, 3) homogeneous with last coordinate 1 and x2 (n, 2), one frame:
    :func:`fhgraph.geometry.sampson.sampson_H_stack`, with NaN and (rounding-)negative values, where H
    is degenerate at a match, made inf, so that such a match supports no hypothesis.
    """
    e = sampson_H_stack(H, X1, x2)
    return np.where(np.isfinite(e) & (e >= 0), e, np.inf)


def spread(x: np.ndarray) -> float:
    """RMS distance (same units as x) of (n, 2) points to their best-fitting line."""
    if len(x) < 3:
        return 0.0
    sv = np.linalg.svd(x - x.mean(axis=0), compute_uv=False)
    return float(sv[1] / np.sqrt(len(x)))
