"""How matches support a plane hypothesis: the Sampson errors of many homographies at once, and the
spread of a plane's points (a line of points is no plane)."""

from __future__ import annotations

import numpy as np

__all__ = ["hypothesis_errors", "spread"]


def hypothesis_errors(H: np.ndarray, X1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Sampson errors (15) (K, n) of K homographies H (K, 3, 3) at n matches, inf where undefined.

    X1 (n, 3) homogeneous with last coordinate 1 and x2 (n, 2), one frame. The formula of
    :func:`fhgraph.geometry.sampson.sampson_H_batch` (the same values, bit for bit, in two thirds of its
    time: no (K, 7, n) stack of its parts, fewer temporaries; RANSAC scores thousands of hypotheses):
    eps = the first two rows of [x2]_x H x1, J = d eps / d (x1, y1, u, v) with rows (p1, p2, 0, h3) and
    (q1, q2, -h3, 0), S = eps^T (J J^T)^-1 eps by the Schur complement. NaN and (rounding-)negative
    values, where H is degenerate at a match, become inf, so that such a match supports no hypothesis.
    """
    H = np.asarray(H, dtype=float)
    u, v = x2[:, 0], x2[:, 1]
    h = H @ X1.T  # (K, 3, n)
    h1, h2, h3 = h[:, 0], h[:, 1], h[:, 2]
    e1 = v * h3
    e1 -= h2
    e2 = u * h3
    np.subtract(h1, e2, out=e2)
    H20, H21 = H[:, 2, 0:1], H[:, 2, 1:2]
    p1 = v * H20
    p1 -= H[:, 1, 0:1]
    p2 = v * H21
    p2 -= H[:, 1, 1:2]
    q1 = u * H20
    np.subtract(H[:, 0, 0:1], q1, out=q1)
    q2 = u * H21
    np.subtract(H[:, 0, 1:2], q2, out=q2)
    hh = h3 * h3
    a = p1 * p1
    a += p2 * p2
    a += hh
    b = p1 * q1
    b += p2 * q2
    c = q1 * q1
    c += q2 * q2
    c += hh
    with np.errstate(divide="ignore", invalid="ignore"):
        ba = b / a
        w = ba * e1
        np.subtract(e2, w, out=w)
        e1 *= e1
        e1 /= a
        b *= ba
        np.subtract(c, b, out=c)
        w *= w
        w /= c
        e1 += w
    return np.where(np.isfinite(e1) & (e1 >= 0), e1, np.inf)


def spread(x: np.ndarray) -> float:
    """RMS distance (same units as x) of (n, 2) points to their best-fitting line."""
    if len(x) < 3:
        return 0.0
    sv = np.linalg.svd(x - x.mean(axis=0), compute_uv=False)
    return float(sv[1] / np.sqrt(len(x)))
