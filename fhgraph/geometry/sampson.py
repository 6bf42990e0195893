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

__all__ = ["EpipolarTerm", "HomographyTerm", "epipolar_residuals", "homography_residuals", "sampson_F", "sampson_H"]


class EpipolarTerm:
    """The epipolar residuals of a fixed point set, with what does not depend on F computed once.

    Arrays are laid out point-last ("structure of arrays"), which keeps every numpy operation on
    contiguous rows: ``residuals(F)`` gives r (N,), ``linearize(F)`` gives (r, J) with
    J = d r / d vec(F) as (9, N). The factor layer keeps one per factor, so each of GTSAM's calls does
    only the F-dependent work (a fixed number of vectorized operations, whatever N).
    """

    def __init__(self, x1: np.ndarray, x2: np.ndarray):
        N = len(x1)
        self.X1 = np.ones((3, N))
        self.X1[:2] = np.asarray(x1, dtype=float).T
        self.X2 = np.ones((3, N))
        self.X2[:2] = np.asarray(x2, dtype=float).T
        self._de = None  # d e / d vec(F) = x2 x1^T, (9, N), built at the first linearization

    def _parts(self, F):
        Fx1 = F @ self.X1  # columns F x1
        Ftx2 = F.T @ self.X2  # columns F^T x2
        e = np.einsum("ij,ij->j", self.X2, Fx1)
        Fx1[2] = 0.0
        Ftx2[2] = 0.0
        g = np.einsum("ij,ij->j", Fx1, Fx1) + np.einsum("ij,ij->j", Ftx2, Ftx2)
        return e, g, Fx1, Ftx2

    def residuals(self, F: np.ndarray) -> np.ndarray:
        e, g, _, _ = self._parts(F)
        return e / np.sqrt(g)

    def linearize(self, F: np.ndarray):
        e, g, P, Q = self._parts(F)
        N = len(e)
        if self._de is None:
            self._de = (self.X2[:, None, :] * self.X1[None, :, :]).reshape(9, N)
        isg = 1.0 / np.sqrt(g)
        # d g / d F_ab / 2 = (F x1)_a x1_b [a < 2] + x2_a (F^T x2)_b [b < 2]
        dg = self.X2[:, None, :] * Q[None, :, :]
        dg += P[:, None, :] * self.X1[None, :, :]
        J = self._de * isg
        J -= (e * isg / g) * dg.reshape(9, N)
        return e * isg, J


class HomographyTerm:
    """The homography residuals of a fixed point set (see :class:`EpipolarTerm`): r as (2, N) (row 0
    the first whitened component of every point, row 1 the second), J = d r / d vec(H) as (2, 9, N)."""

    def __init__(self, x1: np.ndarray, x2: np.ndarray):
        N = len(x1)
        self.X1 = np.ones((3, N))
        self.X1[:2] = np.asarray(x1, dtype=float).T
        self.X = self.X1[:2]
        self.u = np.array(x2[:, 0], dtype=float)
        self.v = np.array(x2[:, 1], dtype=float)
        self._basis = None  # (5, 9, N): d e1, d e2, d a / 2, d b, d c / 2 by vec(H)

    def _parts(self, H):
        h1, h2, h3 = H @ self.X1  # H x1
        u, v = self.u, self.v
        e1 = v * h3 - h2  # first two rows of [x2]_x H x1
        e2 = h1 - u * h3
        # J_i = d eps / d (x, y, u, v): rows (p1, p2, 0, h3) and (q1, q2, -h3, 0); P = (p1, p2)
        c2 = H[2, :2, None]
        P = v * c2
        P -= H[1, :2, None]
        Q = H[0, :2, None] - u * c2
        hh = h3 * h3
        a = np.einsum("ij,ij->j", P, P) + hh
        b = np.einsum("ij,ij->j", P, Q)
        c = np.einsum("ij,ij->j", Q, Q) + hh
        ba = b / a
        d = c - b * ba  # Schur complement: L = [[sqrt(a), 0], [b / sqrt(a), sqrt(d)]]
        w = e2 - ba * e1
        return e1, h3, P, Q, a, ba, d, w

    def residuals(self, H: np.ndarray) -> np.ndarray:
        e1, _, _, _, a, _, d, w = self._parts(H)
        r = np.empty((2, len(e1)))
        np.divide(e1, np.sqrt(a), out=r[0])
        np.divide(w, np.sqrt(d), out=r[1])
        return r

    def linearize(self, H: np.ndarray):
        e1, h3, P, Q, a, ba, d, w = self._parts(H)
        N = len(e1)
        u, v, X = self.u, self.v, self.X
        B = self._basis
        if B is None:  # the parts that do not depend on H; the zero blocks stay zero
            B = self._basis = np.zeros((5, 9, N))
            B[0, 3:6], B[0, 6:9] = -self.X1, v * self.X1  # d e1
            B[1, 0:3], B[1, 6:9] = self.X1, -u * self.X1  # d e2
        h3X = h3 * X
        # d a / 2: H2* (-P, 0), H3* (v P + h3 X, h3);  d b: H1* (P, 0), H2* (-Q, 0), H3* (v Q - u P, 0);
        # d c / 2: H1* (Q, 0), H3* (h3 X - u Q, h3)
        np.negative(P, out=B[2, 3:5])
        np.multiply(v, P, out=B[2, 6:8])
        B[2, 6:8] += h3X
        B[2, 8] = h3
        B[3, 0:2] = P
        np.negative(Q, out=B[3, 3:5])
        np.multiply(v, Q, out=B[3, 6:8])
        B[3, 6:8] -= u * P
        B[4, 0:2] = Q
        np.multiply(u, Q, out=B[4, 6:8])
        np.subtract(h3X, B[4, 6:8], out=B[4, 6:8])
        B[4, 8] = h3
        # r1 = e1 / sqrt(a);  r2 = w / sqrt(d), w = e2 - (b/a) e1, d = c - b^2/a, so
        #   d r1 = A1 de1 + B1 da,   d r2 = C2 de2 + C1 de1 + Cb db + Ca da + Cc dc
        isa = 1.0 / np.sqrt(a)
        g = 1.0 / np.sqrt(d)
        e1a = e1 / a
        r = np.empty((2, N))
        np.multiply(e1, isa, out=r[0])
        np.multiply(w, g, out=r[1])
        dl2 = -w * g / d  # 2 dl
        J = np.empty((2, 9, N))
        np.multiply(B[0], isa, out=J[0])
        J[0] -= (e1a * isa) * B[2]  # 2 B1 times d a / 2
        np.multiply(B[1], g, out=J[1])
        J[1] -= (g * ba) * B[0]
        J[1] -= (g * e1a + dl2 * ba) * B[3]
        J[1] += (2.0 * g * e1a * ba + dl2 * ba * ba) * B[2]
        J[1] += dl2 * B[4]
        return r, J


def epipolar_residuals(F: np.ndarray, x1: np.ndarray, x2: np.ndarray, jacobian: bool = False):
    """Signed Sampson residuals (N,) of x2^T F x1 = 0, and optionally d r / d vec(F), (N, 9)."""
    term = EpipolarTerm(x1, x2)
    if not jacobian:
        return term.residuals(F)
    r, J = term.linearize(F)
    return r, J.T


def homography_residuals(H: np.ndarray, x1: np.ndarray, x2: np.ndarray, jacobian: bool = False):
    """Whitened Sampson residuals (N, 2) of x2 ~ H x1, and optionally d r / d vec(H), (N, 2, 9)."""
    term = HomographyTerm(x1, x2)
    if not jacobian:
        return term.residuals(H).T
    r, J = term.linearize(H)
    return r.T, J.transpose(2, 0, 1)


def sampson_F(F: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Sampson error (14) per point, (N,), in squared units of the points' frame."""
    return epipolar_residuals(F, x1, x2) ** 2


def sampson_H(H: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Sampson error (15) per point, (N,), in squared units of the points' frame."""
    return (homography_residuals(H, x1, x2) ** 2).sum(axis=1)
