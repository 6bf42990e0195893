"""Sampson residuals of the epipolar constraint (14) and the homography constraint (15), batched.

Every function takes (N, 2) points in one frame (pixels or normalized) and returns whitened
residuals r whose squared norm is the Sampson error of the paper:

* epipolar: r_i = x2_i^T F x1_i / sqrt((F x1)_1^2 + (F x1)_2^2 + (F^T x2)_1^2 + (F^T x2)_2^2), so
  r_i^2 = S_F,i of eq. (14) (H&Z eq. 11.9);
* homography: r_i = L_i^{-1} eps_i with L_i L_i^T = J_i J_i^T the Cholesky factor, eps_i the
  two-row algebraic error [x2]_{2,x} H x1 of eq. (22), J_i its 2x4 derivative with respect to the
  four coordinates, so |r_i|^2 = S_H,i of eq. (15) (H&Z eq. 4.13).

With ``jacobian=True`` the exact derivative of r with respect to vec(F) or vec(H) (row-major, 9
entries) is returned as well; it includes the derivative of the Sampson weighting, so that
Gauss-Newton on these residuals minimizes exactly (16).
"""

from __future__ import annotations

import numpy as np

__all__ = ["epipolar_residuals", "homography_residuals", "sampson_F", "sampson_H"]


def epipolar_residuals(F: np.ndarray, x1: np.ndarray, x2: np.ndarray, jacobian: bool = False):
    """Signed Sampson residuals (N,) of x2^T F x1 = 0, and optionally d r / d vec(F), (N, 9)."""
    X1 = np.column_stack([x1, np.ones(len(x1))])
    X2 = np.column_stack([x2, np.ones(len(x2))])
    Fx1 = X1 @ F.T  # (N, 3) rows F x1
    Ftx2 = X2 @ F  # (N, 3) rows F^T x2
    e = np.einsum("ij,ij->i", X2, Fx1)
    g = Fx1[:, 0] ** 2 + Fx1[:, 1] ** 2 + Ftx2[:, 0] ** 2 + Ftx2[:, 1] ** 2
    sg = np.sqrt(g)
    r = e / sg
    if not jacobian:
        return r
    N = len(x1)
    de = (X2[:, :, None] * X1[:, None, :]).reshape(N, 9)  # d e / d F_ab = x2_a x1_b
    dg = np.zeros((N, 3, 3))
    dg[:, 0, :] += 2.0 * Fx1[:, 0:1] * X1
    dg[:, 1, :] += 2.0 * Fx1[:, 1:2] * X1
    dg[:, :, 0] += 2.0 * Ftx2[:, 0:1] * X2
    dg[:, :, 1] += 2.0 * Ftx2[:, 1:2] * X2
    J = de / sg[:, None] - (0.5 * e / (g * sg))[:, None] * dg.reshape(N, 9)
    return r, J


def homography_residuals(H: np.ndarray, x1: np.ndarray, x2: np.ndarray, jacobian: bool = False):
    """Whitened Sampson residuals (N, 2) of x2 ~ H x1, and optionally d r / d vec(H), (N, 2, 9)."""
    N = len(x1)
    X1 = np.column_stack([x1, np.ones(N)])
    u, v = x2[:, 0], x2[:, 1]
    h = X1 @ H.T  # (N, 3) = H x1
    # algebraic error: first two rows of [x2]_x H x1
    e1 = v * h[:, 2] - h[:, 1]
    e2 = h[:, 0] - u * h[:, 2]
    # J_i = d eps / d (x, y, u, v)
    p1 = v * H[2, 0] - H[1, 0]
    p2 = v * H[2, 1] - H[1, 1]
    q1 = H[0, 0] - u * H[2, 0]
    q2 = H[0, 1] - u * H[2, 1]
    h3 = h[:, 2]
    a = p1 * p1 + p2 * p2 + h3 * h3
    b = p1 * q1 + p2 * q2
    c = q1 * q1 + q2 * q2 + h3 * h3
    sa = np.sqrt(a)
    d = c - b * b / a
    sd = np.sqrt(d)
    w = e2 - (b / a) * e1
    r = np.column_stack([e1 / sa, w / sd])
    if not jacobian:
        return r
    # d/d vec(H), columns H11 H12 H13 H21 H22 H23 H31 H32 H33 (row-major), each (N, 9)
    x, y = x1[:, 0], x1[:, 1]
    de1 = np.zeros((N, 9))
    de1[:, 3:6] = -X1
    de1[:, 6:9] = v[:, None] * X1
    de2 = np.zeros((N, 9))
    de2[:, 0:3] = X1
    de2[:, 6:9] = -u[:, None] * X1
    da = np.zeros((N, 9))
    da[:, 3] = -2 * p1
    da[:, 4] = -2 * p2
    da[:, 6] = 2 * (p1 * v + h3 * x)
    da[:, 7] = 2 * (p2 * v + h3 * y)
    da[:, 8] = 2 * h3
    db = np.zeros((N, 9))
    db[:, 0] = p1
    db[:, 1] = p2
    db[:, 3] = -q1
    db[:, 4] = -q2
    db[:, 6] = v * q1 - u * p1
    db[:, 7] = v * q2 - u * p2
    dc = np.zeros((N, 9))
    dc[:, 0] = 2 * q1
    dc[:, 1] = 2 * q2
    dc[:, 6] = 2 * (h3 * x - u * q1)
    dc[:, 7] = 2 * (h3 * y - u * q2)
    dc[:, 8] = 2 * h3
    ba = (b / a)[:, None]
    dr1 = de1 / sa[:, None] - (0.5 * e1 / (a * sa))[:, None] * da
    dw = de2 - e1[:, None] * (db / a[:, None] - (b / (a * a))[:, None] * da) - ba * de1
    dd = dc - 2 * ba * db + ba * ba * da
    dr2 = dw / sd[:, None] - (0.5 * w / (d * sd))[:, None] * dd
    return r, np.stack([dr1, dr2], axis=1)


def sampson_F(F: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Sampson error (14) per point, (N,), in squared units of the points' frame."""
    return epipolar_residuals(F, x1, x2) ** 2


def sampson_H(H: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Sampson error (15) per point, (N,), in squared units of the points' frame."""
    return (homography_residuals(H, x1, x2) ** 2).sum(axis=1)
