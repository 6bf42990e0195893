"""Two-view geometry from camera matrices (H&Z Sec. 9.2 and 13.1)."""

from __future__ import annotations

import numpy as np

from .normalization import normalize_matrix
from .parameterization import skew

__all__ = ["camera_centre", "fundamental_from_cameras", "homography_from_plane", "project"]


def camera_centre(P: np.ndarray) -> np.ndarray:
    """Homogeneous centre C (4,) of a 3x4 camera, P C = 0, unit norm."""
    _, _, Vt = np.linalg.svd(np.asarray(P, dtype=float))
    return Vt[-1]


def fundamental_from_cameras(P1: np.ndarray, P2: np.ndarray) -> np.ndarray:
    """F (3, 3) with x2^T F x1 = 0 for x1 ~ P1 X, x2 ~ P2 X: F = [e2]_x P2 P1^+ (H&Z eq. 9.1).

    Normalized to unit Frobenius norm with its entry of largest magnitude positive. This is the
    calibrated F of the paper's real experiment ("CALI").
    """
    P1, P2 = _check_camera(P1, "P1"), _check_camera(P2, "P2")
    C1 = camera_centre(P1)
    e2 = P2 @ C1
    if np.linalg.norm(e2) <= 1e-12 * np.linalg.norm(P2):
        raise ValueError("P1 and P2: the two cameras have the same centre; F is not defined")
    return normalize_matrix(skew(e2) @ P2 @ np.linalg.pinv(P1))


def _check_camera(P, name: str) -> np.ndarray:
    try:
        a = np.asarray(P, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise TypeError(f"{name}: expected a (3, 4) numeric camera matrix, got {type(P).__name__}") from None
    if a.shape != (3, 4):
        raise ValueError(f"P1 and P2: expected (3, 4) camera matrices, got {name} of shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: expected a finite camera matrix")
    sv = np.linalg.svd(a, compute_uv=False)
    if sv[0] == 0 or sv[2] <= 1e-12 * sv[0]:
        raise ValueError(f"{name}: expected a camera matrix of rank 3")
    return a


def homography_from_plane(P1: np.ndarray, P2: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """H (3, 3), x2 ~ H x1, induced by the plane pi (4,), pi^T X = 0 (H&Z result 13.1, general P1).

    Built as H = P2 (I - C1 pi^T / (pi^T C1)) P1^+, which maps the back-projection of x1 onto the plane.
    """
    P1 = np.asarray(P1, dtype=float)
    P2 = np.asarray(P2, dtype=float)
    pi = np.asarray(plane, dtype=float)
    C = camera_centre(P1)
    Pp = np.linalg.pinv(P1)
    # a point of the ray X(t) = P1^+ x + t C on the plane: t = -pi.P1^+x / pi.C
    M = (np.eye(4) - np.outer(C, pi) / (pi @ C)) @ Pp
    return normalize_matrix(P2 @ M)


def project(P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """(N, 2) pixel projections of (N, 3) points X by a 3x4 camera P."""
    Xh = np.column_stack([X, np.ones(len(X))]) @ np.asarray(P).T
    return Xh[:, :2] / Xh[:, 2:3]
