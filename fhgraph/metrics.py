"""Error indices of the paper and compatibility.

* :func:`transfer_error` - eq. (17): RMS one-way transfer distance d(x2_true, H x1_true), pixels.
* :func:`epipolar_error` - eq. (18): RMS over true points of the distances to the epipolar lines in
  both images (the squared distances of x2 to F x1 and of x1 to F^T x2, averaged), pixels.
* :func:`compatibility` - ||H^T F + F^T H|| / ||H^T F|| (Frobenius); 0 for compatible F, H (eq. 1).
* :func:`zhang_distance` - Zhang's distance between two fundamental matrices (the paper's [23]),
  pixels, by Monte Carlo over the visible epipolar lines (see its docstring for the procedure).
"""

from __future__ import annotations

import numpy as np

from ._checks import check_matrix3, check_pair
from ._zhang import zhang_distance
from .geometry.normalization import to_homogeneous

__all__ = ["transfer_error", "epipolar_error", "compatibility", "zhang_distance"]


def transfer_error(H: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> float:
    """Eq. (17): sqrt(mean_i d^2(x2_i, H x1_i)) for (N, 2) true points, pixels."""
    H = check_matrix3(H, "H")
    x1, x2 = check_pair(x1, x2)
    y = to_homogeneous(x1) @ H.T
    d2 = ((y[:, :2] / y[:, 2:3] - x2) ** 2).sum(axis=1)
    return float(np.sqrt(d2.mean()))


def epipolar_error(F: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> float:
    """Eq. (18): sqrt(sum_i [d^2(x2_i, F x1_i) + d^2(x1_i, F^T x2_i)] / (2N)), pixels."""
    F = check_matrix3(F, "F")
    x1, x2 = check_pair(x1, x2)
    X1, X2 = to_homogeneous(x1), to_homogeneous(x2)
    l2, l1 = X1 @ F.T, X2 @ F
    e = np.einsum("ij,ij->i", X2, l2)
    d = e**2 / (l2[:, 0] ** 2 + l2[:, 1] ** 2) + e**2 / (l1[:, 0] ** 2 + l1[:, 1] ** 2)
    return float(np.sqrt(d.sum() / (2 * len(e))))


def compatibility(H: np.ndarray, F: np.ndarray) -> float:
    """||H^T F + F^T H||_F / ||H^T F||_F: zero when H^T F is skew-symmetric (eq. 1); scale-free."""
    M = check_matrix3(H, "H").T @ check_matrix3(F, "F")
    n = np.linalg.norm(M)
    if n == 0:
        raise ValueError("H, F: H^T F is zero (H maps onto the epipole); compatibility is not defined")
    return float(np.linalg.norm(M + M.T) / n)
