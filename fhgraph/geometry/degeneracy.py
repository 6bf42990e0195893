"""Degeneracy tests of point sets: collinearity and the rank of the linear F and H systems."""

from __future__ import annotations

import numpy as np

from .normalization import hartley_transform, to_homogeneous

__all__ = ["design_rank", "group_line_distances", "is_collinear"]


def group_line_distances(x: np.ndarray, pos: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per group g of (N, 2) points x (the points with pos == g, n[g] of them): the RMS distance of
    its points to their centroid along the group's principal direction and across it (to its best
    line), pixels. Returns (along (G,), across (G,))."""
    G = len(n)
    c = np.stack([np.bincount(pos, x[:, 0], G), np.bincount(pos, x[:, 1], G)], axis=1) / n[:, None]
    p = x - c[pos]
    a = np.bincount(pos, p[:, 0] * p[:, 0], G)
    b = np.bincount(pos, p[:, 0] * p[:, 1], G)
    cc = np.bincount(pos, p[:, 1] * p[:, 1], G)
    t = 0.5 * np.arctan2(2.0 * b, a - cc)  # principal direction of the 2x2 scatter matrix
    across = np.bincount(pos, (p[:, 1] * np.cos(t)[pos] - p[:, 0] * np.sin(t)[pos]) ** 2, G)
    along = np.maximum(a + cc - across, 0.0)
    return np.sqrt(along / n), np.sqrt(across / n)


def is_collinear(x: np.ndarray, rtol: float = 1e-9) -> bool:
    """True when (N, 2) points lie on one line to relative precision ``rtol``: the RMS distance to
    their best line is at most rtol times their spread along it."""
    sv = np.linalg.svd(x - x.mean(axis=0), compute_uv=False)
    return bool(sv[1] / np.sqrt(len(x)) <= rtol * max(sv[0], 1e-300))


def design_rank(x1: np.ndarray, x2: np.ndarray, rows: int) -> int:
    """Numerical rank (relative 1e-9) of the Hartley-normalized linear system of x2^T F x1 = 0
    (rows == 1, N x 9) or of x2 ~ H x1 (rows == 2, 2N x 9), for (N, 2) matches x1, x2.

    F is determined (up to the rank-2 constraint) when the rank is 8, H when it is 8."""
    p1 = to_homogeneous(x1) @ hartley_transform(x1).T
    p2 = to_homogeneous(x2) @ hartley_transform(x2).T
    if rows == 1:
        M = (p2[:, :, None] * p1[:, None, :]).reshape(len(p1), 9)
    else:
        z = np.zeros_like(p1)
        M = np.vstack([np.hstack([z, -p2[:, 2:3] * p1, p2[:, 1:2] * p1]),
                       np.hstack([p2[:, 2:3] * p1, z, -p2[:, 0:1] * p1])])
    sv = np.linalg.svd(M, compute_uv=False)
    return int(np.sum(sv > 1e-9 * sv[0])) if sv[0] > 0 else 0
