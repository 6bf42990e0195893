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
    H = np.asarray(H, dtype=float)
    rows = max(1, _CHUNK_ELEMENTS // max(len(X1), 1))
    if len(H) <= rows:
        return _errors(H, X1, x2)
    # in blocks of hypotheses: the dozen temporaries of sampson_H_stack for 100 hypotheses at a
    # thousand matches or more (AdelaideRMF-H) are near a megabyte each, beyond the caches and fresh
    # pages from the allocator every time (measured: AdelaideRMF-H 88 -> 84 ms per scene; same
    # values: the errors of one hypothesis do not depend on the others)
    out = np.empty((len(H), len(X1)))
    for i in range(0, len(H), rows):
        out[i:i + rows] = _errors(H[i:i + rows], X1, x2)
    return out


#: most elements (hypotheses x matches) of one block of :func:`hypothesis_errors` (320 KB of float64)
_CHUNK_ELEMENTS = 40_000


def _errors(H, X1, x2):
    e = sampson_H_stack(H, X1, x2)
    bad = e >= 0  # False for NaN and negative values; +inf stays inf
    np.logical_not(bad, out=bad)
    np.copyto(e, np.inf, where=bad)  # in place: a third of the time of np.where(...)
    return e


def spread(x: np.ndarray) -> float:
    """RMS distance (same units as x) of (n, 2) points to their best-fitting line."""
    if len(x) < 3:
        return 0.0
    sv = np.linalg.svd(x - x.mean(axis=0), compute_uv=False)
    return float(sv[1] / np.sqrt(len(x)))
