"""Coordinate normalization and the sign/scale convention for 3x3 matrices.

Two kinds of normalization are used, and they must not be confused:

* :func:`hartley_transform` - Hartley's per-image similarity (centroid to the origin, mean distance
  sqrt(2)), for the *linear* methods (normalized 8-point, normalized DLT; H&Z Sec. 4.4.4, 11.2).
* :func:`common_scale_transforms` - a translation per image and **one common scale** for both images,
  for the nonlinear (Sampson) refinement. Under such a pair of similarities the Sampson errors (14)
  and (15) of every model scale by s^2, so the minimizer is unchanged; per-image scales would change it.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "to_homogeneous",
    "hartley_parts",
    "hartley_transform",
    "similarity",
    "common_scale_transforms",
    "normalize_matrix",
    "normalize_vector",
]


def to_homogeneous(x: np.ndarray) -> np.ndarray:
    """(N, 2) inhomogeneous points -> (N, 3) with a last coordinate of 1."""
    return np.column_stack([x, np.ones(len(x))])


def hartley_parts(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Hartley's normalization of (N, 2) points as (T x for every point (N, 2), centroid c, scale s),
    T x = s (x - c): centroid 0, mean distance sqrt(2) from the origin."""
    n = len(x)
    c = np.full(n, 1.0 / n) @ x  # the mean (a product: faster than a reduction over axis 0)
    p = x - c
    d = np.hypot(p[:, 0], p[:, 1]).sum() / n
    # points that coincide to rounding (their mean is off by an ulp) have no scale: only translate
    s = float(np.sqrt(2.0) / d) if d > 1e-12 * max(float(np.abs(c).max()), 1.0) else 1.0
    p *= s
    return p, c, s


def similarity(c: np.ndarray, s: float) -> np.ndarray:
    """T (3, 3) with T x = s (x - c) for inhomogeneous x."""
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])


def hartley_transform(x: np.ndarray) -> np.ndarray:
    """Hartley's normalizing similarity T (3, 3) for (N, 2) points: T x has centroid 0, mean norm sqrt(2)."""
    _, c, s = hartley_parts(x)
    return similarity(c, s)


def common_scale_transforms(x1: np.ndarray, x2: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Similarities T1, T2 (3, 3) that centre each image's points and share one scale s.

    s = sqrt(2) / (mean distance of the points of both images to their own centroid). Returns
    (T1, T2, s). Sampson errors computed in the normalized frames equal s^2 times those in pixels.
    """
    w = np.full(len(x1), 1.0 / len(x1))
    c1, c2 = w @ x1, w @ x2  # the means (products: faster than reductions over axis 0)
    p1, p2 = x1 - c1, x2 - c2
    d = 0.5 * (w @ np.hypot(p1[:, 0], p1[:, 1]) + w @ np.hypot(p2[:, 0], p2[:, 1]))
    s = float(np.sqrt(2.0) / d) if d > 1e-12 * max(float(np.abs(c1).max()), float(np.abs(c2).max()), 1.0) else 1.0
    T1, T2 = similarity(c1, s), similarity(c2, s)
    return T1, T2, s


def normalize_matrix(M: np.ndarray) -> np.ndarray:
    """Scale M to unit Frobenius norm with its entry of largest magnitude positive (F and H convention)."""
    M = np.asarray(M, dtype=float)
    if not M.size:
        raise ValueError("normalize_matrix: expected a finite non-zero matrix")
    scale = M.flat[np.argmax(np.abs(M))]  # the entry of largest magnitude; a NaN or inf entry wins
    if not np.isfinite(scale) or scale == 0:
        raise ValueError("normalize_matrix: expected a finite non-zero matrix")
    # by that entry first: it becomes +1 (the sign convention), and tiny or huge M do not under/overflow
    M = M / scale
    M /= np.sqrt(np.vdot(M, M))
    return M


def normalize_vector(v: np.ndarray) -> np.ndarray:
    """Unit vector with its entry of largest magnitude positive (the convention for e2)."""
    v = np.asarray(v, dtype=float)
    v = v / np.linalg.norm(v)
    if v[np.argmax(np.abs(v))] < 0:
        v = -v
    return v
