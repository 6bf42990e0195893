"""Linear estimators: the normalized 8-point algorithm and the normalized DLT (the paper's NORM).

H&Z (2nd ed.) Algorithm 11.1 (F, with the singularity constraint enforced by SVD) and Algorithm 4.2
(H). Both work in Hartley-normalized coordinates and return pixel-frame matrices normalized by
:func:`fhgraph.geometry.normalize_matrix`.
"""

from __future__ import annotations

import numpy as np

from .normalization import hartley_transform, normalize_matrix, to_homogeneous

__all__ = ["eight_point", "dlt_homography", "enforce_rank2"]


def enforce_rank2(F: np.ndarray) -> np.ndarray:
    """Closest rank-2 matrix in Frobenius norm (zero the smallest singular value)."""
    U, S, Vt = np.linalg.svd(F)
    return U @ np.diag([S[0], S[1], 0.0]) @ Vt


def eight_point(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Normalized 8-point F from (N, 2) pixel points, N >= 8; x2^T F x1 = 0, rank 2, unit norm."""
    T1, T2 = hartley_transform(x1), hartley_transform(x2)
    p1 = to_homogeneous(x1) @ T1.T
    p2 = to_homogeneous(x2) @ T2.T
    # row i: kron(x2_i, x1_i) . vec_rowmajor(F) = x2_i^T F x1_i
    M = (p2[:, :, None] * p1[:, None, :]).reshape(len(p1), 9)
    _, _, Vt = np.linalg.svd(M, full_matrices=False) if len(M) >= 9 else np.linalg.svd(M)
    F = enforce_rank2(Vt[-1].reshape(3, 3))
    return normalize_matrix(T2.T @ F @ T1)


def dlt_homography(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Normalized DLT H from (N, 2) pixel points, N >= 4; x2 ~ H x1, unit norm."""
    T1, T2 = hartley_transform(x1), hartley_transform(x2)
    p1 = to_homogeneous(x1) @ T1.T
    p2 = to_homogeneous(x2) @ T2.T
    n = len(p1)
    z = np.zeros((n, 3))
    u, v, w = p2[:, 0:1], p2[:, 1:2], p2[:, 2:3]
    # two rows of [x2]_x (x) x1^T per point (H&Z eq. 4.3), vec(H) row-major
    r1 = np.hstack([z, -w * p1, v * p1])
    r2 = np.hstack([w * p1, z, -u * p1])
    M = np.vstack([r1, r2])
    _, _, Vt = np.linalg.svd(M, full_matrices=len(M) < 9)
    H = Vt[-1].reshape(3, 3)
    return normalize_matrix(np.linalg.solve(T2, H @ T1))
