"""Linear estimators: the normalized 8-point algorithm and the normalized DLT (the paper's NORM).

H&Z (2nd ed.) Algorithm 11.1 (F, with the singularity constraint enforced by SVD) and Algorithm 4.2
(H). Both work in Hartley-normalized coordinates and return pixel-frame matrices normalized by
:func:`fhgraph.geometry.normalize_matrix`.
"""

from __future__ import annotations

import numpy as np

from .normalization import hartley_parts, normalize_matrix, similarity, to_homogeneous
from .parameterization import skew

__all__ = ["eight_point", "dlt_homography", "enforce_rank2", "plane_parallax_F"]


def enforce_rank2(F: np.ndarray) -> np.ndarray:
    """Closest rank-2 matrix in Frobenius norm (zero the smallest singular value)."""
    U, S, Vt = np.linalg.svd(F)
    return U @ np.diag([S[0], S[1], 0.0]) @ Vt


def _right_null_vector(M: np.ndarray, gram: bool = False) -> np.ndarray:
    """The right singular vector of the least singular value of M (n, 9), n >= 1.

    A tall M (over 1000 rows) is first reduced to the 9 x 9 triangle R of its QR factorization
    (M^T M = R^T R: the same singular values and right singular vectors, with Householder's backward
    stability): about half the time of an SVD of M, which would also form its n x 9 left singular
    vectors (below 1000 rows the extra call costs more than it saves). ``gram=True``: the eigenvector
    of the least eigenvalue of M^T M (a tenth of the time; squares M's condition number, so only for
    callers that need no more than a rough fit, such as a model-selection test)."""
    if gram:
        return np.linalg.eigh(M.T @ M)[1][:, 0]
    if len(M) > 1000:
        M = np.linalg.qr(M, mode="r")
    _, _, Vt = np.linalg.svd(M, full_matrices=len(M) < 9)
    return Vt[-1]


def eight_point(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Normalized 8-point F from (N, 2) pixel points, N >= 8; x2^T F x1 = 0, rank 2, unit norm."""
    p1, c1, s1 = hartley_parts(x1)
    p2, c2, s2 = hartley_parts(x2)
    n = len(p1)
    # row i: kron(x2_i, x1_i) . vec_rowmajor(F) = x2_i^T F x1_i, with homogeneous coordinates 1
    M = np.empty((n, 3, 3))
    M[:, :2, :2] = p2[:, :, None] * p1[:, None, :]
    M[:, :2, 2] = p2
    M[:, 2, :2] = p1
    M[:, 2, 2] = 1.0
    F = enforce_rank2(_right_null_vector(M.reshape(n, 9)).reshape(3, 3))
    return normalize_matrix(similarity(c2, s2).T @ F @ similarity(c1, s1))  # F in pixels: T2^T F T1


def dlt_homography(x1: np.ndarray, x2: np.ndarray, gram: bool = False) -> np.ndarray:
    """Normalized DLT H from (N, 2) pixel points, N >= 4; x2 ~ H x1, unit norm. ``gram``: the null
    vector from the normal equations (faster, less accurate; see :func:`_right_null_vector`)."""
    p1, c1, s1 = hartley_parts(x1)
    p2, c2, s2 = hartley_parts(x2)
    n = len(p1)
    # two rows of [x2]_x (x) x1^T per point (H&Z eq. 4.3), vec(H) row-major, homogeneous coordinates 1:
    # (0, -x1^T, v x1^T) and (x1^T, 0, -u x1^T)
    M = np.zeros((2, n, 3, 3))
    M[0, :, 1, :2] = -p1
    M[0, :, 1, 2] = -1.0
    M[0, :, 2, :2] = p2[:, 1:2] * p1
    M[0, :, 2, 2] = p2[:, 1]
    M[1, :, 0, :2] = p1
    M[1, :, 0, 2] = 1.0
    M[1, :, 2, :2] = -p2[:, 0:1] * p1
    M[1, :, 2, 2] = -p2[:, 0]
    H = _right_null_vector(M.reshape(2 * n, 9), gram).reshape(3, 3)
    # H in pixels: T2^-1 H T1, T2^-1 = [[1/s, 0, c], [0, 1/s, c], [0, 0, 1]]
    iT2 = np.array([[1.0 / s2, 0.0, c2[0]], [0.0, 1.0 / s2, c2[1]], [0.0, 0.0, 1.0]])
    return normalize_matrix(iT2 @ H @ similarity(c1, s1))


def plane_parallax_F(H: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray | None:
    """F = [e2]_x H from a plane's H and >= 2 (N, 2) pixel matches off that plane (H&Z Sec. 13.3,
    plane + parallax), unit norm; None when fewer than 2 matches show parallax.

    Each off-plane match gives a line x2 x (H x1) through e2; e2 is their least-squares meet.
    """
    lines = np.cross(to_homogeneous(x2), to_homogeneous(x1) @ H.T)
    norms = np.linalg.norm(lines, axis=1)
    keep = norms > 1e-12 * max(float(norms.max(initial=0.0)), 1e-300)
    if keep.sum() < 2:  # matches that H maps exactly carry no parallax
        return None
    _, _, Vt = np.linalg.svd(lines[keep] / norms[keep, None], full_matrices=False)
    return normalize_matrix(skew(Vt[-1]) @ H)
