"""How matches support a plane hypothesis: the Sampson errors of many homographies at once, and the
spread of a plane's points (a line of points is no plane)."""

from __future__ import annotations

import threading

import numpy as np

from ..geometry.sampson import STACK_WORK, sampson_H_stack_into

__all__ = ["hypothesis_errors", "spread"]


def hypothesis_errors(H: np.ndarray, X1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Sampson errors (15) (K, n) of K homographies H (K, 3, 3) at n matches, inf where undefined.

    X1 (n, 3) homogeneous with last coordinate 1 and x2 (n, 2), one frame:
    :func:`fhgraph.geometry.sampson.sampson_H_stack`, with NaN and (rounding-)negative values, where H
    is degenerate at a match, made inf, so that such a match supports no hypothesis.
    """
    H = np.asarray(H, dtype=float)
    K, n = len(H), len(X1)
    rows = max(1, min(K, _CHUNK_ELEMENTS // max(n, 1)))
    # in blocks of hypotheses, with the temporaries in this thread's work arrays: fresh ones for
    # every block (a dozen arrays of up to a megabyte at 100 hypotheses) cost new pages from the
    # allocator each time, which took as long as the arithmetic (same values: the errors of one
    # hypothesis do not depend on the others)
    work, h = _work_arrays(rows * n)
    out = np.empty((K, n))
    for i in range(0, K, rows):
        block = H[i:i + rows]
        k = len(block)
        e = sampson_H_stack_into(block, X1, x2, out[i:i + k], work, h[:k * 3 * n].reshape(k, 3, n))
        bad = e >= 0  # False for NaN and negative values; +inf stays inf
        np.logical_not(bad, out=bad)
        np.copyto(e, np.inf, where=bad)  # in place: a third of the time of np.where(...)
    return out


#: most elements (hypotheses x matches) of one block of :func:`hypothesis_errors` (160 KB of float64)
_CHUNK_ELEMENTS = 20_000

_WORK = threading.local()


def _work_arrays(size: int):
    """This thread's work arrays for :func:`sampson_H_stack_into` of ``size`` elements (K n) or more."""
    if getattr(_WORK, "size", 0) < size:
        _WORK.size, _WORK.arrays = size, (np.empty((STACK_WORK, size)), np.empty(3 * size))
    return _WORK.arrays


def spread(x: np.ndarray) -> float:
    """RMS distance (same units as x) of (n, 2) points to their best-fitting line."""
    if len(x) < 3:
        return 0.0
    sv = np.linalg.svd(x - x.mean(axis=0), compute_uv=False)
    return float(sv[1] / np.sqrt(len(x)))
