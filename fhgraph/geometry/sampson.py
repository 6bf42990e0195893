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
    x, y = x1[:, 0], x1[:, 1]
    u, v = x2[:, 0], x2[:, 1]
    h1 = H[0, 0] * x + H[0, 1] * y + H[0, 2]
    h2 = H[1, 0] * x + H[1, 1] * y + H[1, 2]
    h3 = H[2, 0] * x + H[2, 1] * y + H[2, 2]
    # algebraic error: first two rows of [x2]_x H x1
    e1 = v * h3 - h2
    e2 = h1 - u * h3
    # J_i = d eps / d (x, y, u, v): rows (p1, p2, 0, h3) and (q1, q2, -h3, 0)
    p1 = v * H[2, 0] - H[1, 0]
    p2 = v * H[2, 1] - H[1, 1]
    q1 = H[0, 0] - u * H[2, 0]
    q2 = H[0, 1] - u * H[2, 1]
    hh = h3 * h3
    a = p1 * p1 + p2 * p2 + hh
    b = p1 * q1 + p2 * q2
    c = q1 * q1 + q2 * q2 + hh
    sa = np.sqrt(a)
    ba = b / a
    d = c - b * ba
    sd = np.sqrt(d)
    w = e2 - ba * e1
    r = np.empty((N, 2))
    r[:, 0] = e1 / sa
    r[:, 1] = w / sd
    if not jacobian:
        return r
    # r1 = e1 / sqrt(a);  r2 = w / sqrt(d), w = e2 - (b/a) e1, d = c - b^2/a. With the derivatives of
    # e1, e2, a, b, c with respect to vec(H) (row-major), both rows are combinations
    #   d r1 = A1 de1 + B1 da,   d r2 = C2 de2 + C1 de1 + Cb db + Ca da + Cc dc
    A1 = 1.0 / sa
    B1 = -0.5 * e1 / (a * sa)
    g = 1.0 / sd
    dl = -0.5 * w / (d * sd)
    C2 = g
    C1 = -g * ba
    Cb = -g * e1 / a - 2.0 * dl * ba
    Ca = g * e1 * ba / a + dl * ba * ba
    Cc = dl
    # non-zero entries: de1: H2* = -X, H3* = v X; de2: H1* = X, H3* = -u X;
    # da: H21 -2p1, H22 -2p2, H31 2(p1 v + h3 x), H32 2(p2 v + h3 y), H33 2 h3;
    # db: H11 p1, H12 p2, H21 -q1, H22 -q2, H31 v q1 - u p1, H32 v q2 - u p2;
    # dc: H11 2 q1, H12 2 q2, H31 2(h3 x - u q1), H32 2(h3 y - u q2), H33 2 h3
    J = np.empty((N, 2, 9))
    J1, J2 = J[:, 0], J[:, 1]
    J1[:, 0] = J1[:, 1] = J1[:, 2] = 0.0
    J1[:, 3] = -A1 * x - 2.0 * B1 * p1
    J1[:, 4] = -A1 * y - 2.0 * B1 * p2
    J1[:, 5] = -A1
    J1[:, 6] = A1 * v * x + 2.0 * B1 * (p1 * v + h3 * x)
    J1[:, 7] = A1 * v * y + 2.0 * B1 * (p2 * v + h3 * y)
    J1[:, 8] = A1 * v + 2.0 * B1 * h3
    J2[:, 0] = C2 * x + Cb * p1 + 2.0 * Cc * q1
    J2[:, 1] = C2 * y + Cb * p2 + 2.0 * Cc * q2
    J2[:, 2] = C2
    J2[:, 3] = -C1 * x - Cb * q1 - 2.0 * Ca * p1
    J2[:, 4] = -C1 * y - Cb * q2 - 2.0 * Ca * p2
    J2[:, 5] = -C1
    J2[:, 6] = ((C1 * v - C2 * u) * x + Cb * (v * q1 - u * p1) + 2.0 * Ca * (p1 * v + h3 * x)
                + 2.0 * Cc * (h3 * x - u * q1))
    J2[:, 7] = ((C1 * v - C2 * u) * y + Cb * (v * q2 - u * p2) + 2.0 * Ca * (p2 * v + h3 * y)
                + 2.0 * Cc * (h3 * y - u * q2))
    J2[:, 8] = C1 * v - C2 * u + 2.0 * (Ca + Cc) * h3
    return r, J


def sampson_F(F: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Sampson error (14) per point, (N,), in squared units of the points' frame."""
    return epipolar_residuals(F, x1, x2) ** 2


def sampson_H(H: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Sampson error (15) per point, (N,), in squared units of the points' frame."""
    return (homography_residuals(H, x1, x2) ** 2).sum(axis=1)
