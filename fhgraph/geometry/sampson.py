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

__all__ = ["EpipolarTerm", "HomographyTerm", "HomographyTerms", "plane_groups", "epipolar_residuals",
           "homography_residuals", "sampson_F", "sampson_H", "sampson_H_batch", "sampson_H_stack",
           "sampson_H_stack_into"]


# Below this many points a term stores, for each of the 9 entries of vec(M), the quantities that are
# linear in M (M = F or H), so that each evaluation of the residuals gets all of them with one matrix
# product instead of a dozen small numpy operations (whose fixed cost dominates at small N). Memory:
# about 0.4 kB (F) and 0.5 kB (H) per point, so at most 0.5 MB per factor. Above it they are computed
# directly (the same formulas; at such N the fixed cost per operation no longer matters). The
# Jacobian's parts are always computed directly: a map for them costs more to build than it saves in
# the few linearizations of a typical solve (measured: 52 us to build at 100 points, 6 us saved each).
PRECOMPUTE_MAX_POINTS = 1024

# HomographyTerms stacks planes up to this many points in all (see plane_groups); larger planes are
# evaluated one by one: the stacked pass saves fixed costs per numpy operation, which only matter at
# small N, while its temporaries grow with the total (measured at 100,000 matches: 85 MiB peak against 52).
STACK_MAX_POINTS = 4096


def plane_groups(sizes: list) -> list:
    """Consecutive plane positions packed into groups of at most STACK_MAX_POINTS points in all (a
    larger plane is a group of its own): the planes that one HomographyTerms evaluates together."""
    groups, total = [], 0
    for k, n in enumerate(sizes):
        if groups and total + n <= STACK_MAX_POINTS:
            groups[-1].append(k)
            total += n
        else:
            groups.append([k])
            total = n
    return groups


class _LinearMaps:
    """Quantities linear in M, directly or from a precomputed map (one product with vec(M))."""

    def _setup(self, N: int, precompute):
        self._map = None
        if precompute is None:
            precompute = N <= PRECOMPUTE_MAX_POINTS
        if precompute:
            res = self._res_map()  # (9, rows, N): the parts for the 9 unit matrices
            self._map = (res.reshape(9, -1), res.shape[1:])
        self._last = None  # (M bytes, parts) of the last evaluation: GTSAM linearizes where it last
        # evaluated the error (an accepted step), so the residual part is not computed twice

    def __len__(self) -> int:
        """The number of points."""
        return self.X1.shape[1]

    def _res_lin(self, M):
        if self._map is None:
            return self._res_direct(M)
        R, rs = self._map
        return (M.reshape(9) @ R).reshape(rs)

    def _parts(self, M):
        key = M.tobytes()
        last = self._last
        if last is not None and last[0] == key:
            return last[1]
        parts = self._compute(self._res_lin(M))
        self._last = (key, parts)
        return parts


class EpipolarTerm(_LinearMaps):
    """The epipolar residuals of a fixed point set, with what does not depend on F computed once.

    Arrays are laid out point-last ("structure of arrays"), which keeps every numpy operation on
    contiguous rows: ``residuals(F)`` gives r (N,), ``linearize(F)`` gives (r, J) with
    J = d r / d vec(F) as (9, N). The factor layer keeps one per factor, so each of GTSAM's calls does
    only the F-dependent work (a fixed number of vectorized operations, whatever N). ``precompute``:
    store the linear map of the residual parts (default: when N <= PRECOMPUTE_MAX_POINTS).
    """

    def __init__(self, x1: np.ndarray, x2: np.ndarray, precompute=None):
        N = len(x1)
        self.X1 = np.ones((3, N))
        self.X1[:2] = np.asarray(x1, dtype=float).T
        self.X2 = np.ones((3, N))
        self.X2[:2] = np.asarray(x2, dtype=float).T
        self._de = None  # d e / d vec(F) = x2 x1^T, (9, N), built at the first linearization
        self._setup(N, precompute)

    def _res_direct(self, F):
        """(..., 5, N) for F (..., 3, 3): e = x2^T F x1, the first two entries of F x1 and of F^T x2."""
        out = np.empty(F.shape[:-2] + (5, self.X1.shape[1]))
        Fx1 = F @ self.X1
        out[..., 0, :] = np.einsum("...ij,ij->...j", Fx1, self.X2)
        out[..., 1:3, :] = Fx1[..., :2, :]
        out[..., 3:5, :] = np.swapaxes(F[..., :, :2], -1, -2) @ self.X2
        return out

    def _res_map(self):
        """(9, 5, N): the parts of _res_direct for the unit matrices (entry (a, b) of F at index 3a + b)."""
        X1, X2 = self.X1, self.X2
        R = np.zeros((3, 3, 5, X1.shape[1]))
        R[:, :, 0] = X2[:, None] * X1[None]  # e = sum_ab F_ab x2_a x1_b
        R[0, :, 1] = R[1, :, 2] = X1  # (F x1)_a = sum_b F_ab x1_b
        R[:, 0, 3] = R[:, 1, 4] = X2  # (F^T x2)_b = sum_a F_ab x2_a
        return R.reshape(9, 5, -1)

    def _jac_direct(self, F, lin):
        """(..., 9, N): d g / d vec(F) / 2 = (F x1)_a x1_b [a < 2] + x2_a (F^T x2)_b [b < 2]."""
        Q = np.zeros(lin.shape[:-2] + (1, 3, lin.shape[-1]))
        Q[..., 0, :2, :] = lin[..., 3:5, :]
        dg = self.X2[:, None, :] * Q
        dg[..., :2, :, :] += lin[..., 1:3, None, :] * self.X1
        return dg.reshape(lin.shape[:-2] + (9, -1))

    @staticmethod
    def _compute(lin):
        P = lin[1:5]
        return lin[0], np.einsum("ij,ij->j", P, P), lin

    def residuals(self, F: np.ndarray) -> np.ndarray:
        e, g, _ = self._parts(F)
        return e / np.sqrt(g)

    def linearize(self, F: np.ndarray):
        e, g, lin = self._parts(F)
        N = len(e)
        if self._de is None:
            self._de = (self.X2[:, None, :] * self.X1[None, :, :]).reshape(9, N)
        isg = 1.0 / np.sqrt(g)
        J = self._de * isg
        J -= (e * isg / g) * self._jac_direct(F, lin)
        return e * isg, J


class HomographyTerm(_LinearMaps):
    """The homography residuals of a fixed point set (see :class:`EpipolarTerm`): r as (2, N) (row 0
    the first whitened component of every point, row 1 the second), J = d r / d vec(H) as (2, 9, N)."""

    def __init__(self, x1: np.ndarray, x2: np.ndarray, precompute=None):
        N = len(x1)
        self.X1 = np.ones((3, N))
        self.X1[:2] = np.asarray(x1, dtype=float).T
        self.u = np.array(x2[:, 0], dtype=float)
        self.v = np.array(x2[:, 1], dtype=float)
        self._de = None  # d e1 and d e2 by vec(H) (2, 9, N), built at the first linearization
        self._setup(N, precompute)

    def _de_parts(self):
        if self._de is None:  # they do not depend on H: e1 = v h3 - h2, e2 = h1 - u h3
            de = np.zeros((2, 9, len(self.u)))
            de[0, 3:6], de[0, 6:9] = -self.X1, self.v * self.X1
            de[1, 0:3], de[1, 6:9] = self.X1, -self.u * self.X1
            self._de = de
        return self._de

    def _res_direct(self, H):
        """(..., 7, N) for H (..., 3, 3): e1, e2 (the first two rows of [x2]_x H x1), p1, p2, q1, q2
        and h3, where J_i = d eps / d (x, y, u, v) has rows (p1, p2, 0, h3) and (q1, q2, -h3, 0)."""
        u, v = self.u, self.v
        out = np.empty(H.shape[:-2] + (7, len(u)))
        h = H @ self.X1
        h1, h2, h3 = h[..., 0, :], h[..., 1, :], h[..., 2, :]
        out[..., 0, :] = v * h3 - h2
        out[..., 1, :] = h1 - u * h3
        c2 = H[..., 2, :2, None]
        np.subtract(v * c2, H[..., 1, :2, None], out=out[..., 2:4, :])
        np.subtract(H[..., 0, :2, None], u * c2, out=out[..., 4:6, :])
        out[..., 6, :] = h3
        return out

    def _res_map(self):
        """(9, 7, N): the parts of _res_direct for the unit matrices (entry (a, b) of H at index 3a + b)."""
        X, u, v = self.X1, self.u, self.v
        R = np.zeros((9, 7, len(u)))
        R[3:6, 0], R[6:9, 0] = -X, v * X  # e1 = v h3 - h2
        R[0:3, 1], R[6:9, 1] = X, -u * X  # e2 = h1 - u h3
        R[6, 2] = R[7, 3] = v  # p_k = v H[2, k] - H[1, k]
        R[3, 2] = R[4, 3] = -1.0
        R[0, 4] = R[1, 5] = 1.0  # q_k = H[0, k] - u H[2, k]
        R[6, 4] = R[7, 5] = -u
        R[6:9, 6] = X  # h3
        return R

    def _jac_direct(self, H, lin):
        """(..., 3, 9, N): d a / 2, d b and d c / 2 by vec(H), a, b, c the entries of J_i J_i^T:
        d a / 2: H2* (-P, 0), H3* (v P + h3 X, h3);  d b: H1* (P, 0), H2* (-Q, 0), H3* (v Q - u P, 0);
        d c / 2: H1* (Q, 0), H3* (h3 X - u Q, h3), with P = (p1, p2), Q = (q1, q2), X = (x, y)."""
        u, v = self.u, self.v
        P, Q, h3 = lin[..., 2:4, :], lin[..., 4:6, :], lin[..., 6, :]
        h3X = h3[..., None, :] * self.X1[:2]
        B = np.zeros(lin.shape[:-2] + (3, 9, len(u)))
        B[..., 0, 3:5, :] = -P
        B[..., 0, 6:8, :] = v * P + h3X
        B[..., 0, 8, :] = h3
        B[..., 1, 0:2, :] = P
        B[..., 1, 3:5, :] = -Q
        B[..., 1, 6:8, :] = v * Q - u * P
        B[..., 2, 0:2, :] = Q
        B[..., 2, 6:8, :] = h3X - u * Q
        B[..., 2, 8, :] = h3
        return B

    @staticmethod
    def _compute(lin):
        e1, e2 = lin[0], lin[1]
        sq = lin[2:7] * lin[2:7]  # p1^2, p2^2, q1^2, q2^2, h3^2
        a = sq[0] + sq[1]
        a += sq[4]
        c = sq[2] + sq[3]
        c += sq[4]
        b = lin[2] * lin[4]
        b += lin[3] * lin[5]
        ba = b / a
        d = c - b * ba  # Schur complement: L = [[sqrt(a), 0], [b / sqrt(a), sqrt(d)]], L L^T = J J^T
        w = e2 - ba * e1
        return e1, a, ba, d, w, lin

    def whitening_parts(self, H: np.ndarray):
        """The parts of the whitening at H: (P (2, N), Q (2, N), h3 (N,), sqrt(a) (N,), b / a (N,),
        sqrt(d) (N,)), where J_i = d eps / d (x, y, u, v) has rows (P_i, 0, h3_i) and (Q_i, -h3_i, 0),
        and L = [[sqrt(a), 0], [b / sqrt(a), sqrt(d)]] with L L^T = J J^T (r = L^-1 eps)."""
        _, a, ba, d, _, lin = self._parts(H)
        return lin[2:4], lin[4:6], lin[6], np.sqrt(a), ba, np.sqrt(d)

    def residuals(self, H: np.ndarray) -> np.ndarray:
        """(2, N) whitened residuals r = L^-1 eps; inf (or NaN) where J J^T is singular at a match (an H
        that is degenerate there, as a trial step of the solver can propose: its error is then inf,
        and the step is refused), without a floating-point warning."""
        e1, a, _, d, w, _ = self._parts(H)
        r = np.empty((2, len(e1)))
        with np.errstate(divide="ignore", invalid="ignore"):
            np.divide(e1, np.sqrt(a), out=r[0])
            np.divide(w, np.sqrt(d), out=r[1])
        return r

    def linearize(self, H: np.ndarray):
        """(r (2, N), J (2, 9, N)) as :meth:`residuals` and d r / d vec(H); inf or NaN where J J^T is
        singular at a match (as there), without a floating-point warning."""
        e1, a, ba, d, w, lin = self._parts(H)
        N = len(e1)
        Da, Db, Dc = self._jac_direct(H, lin)  # d a / 2, d b, d c / 2
        De1, De2 = self._de_parts()
        # r1 = e1 / sqrt(a), r2 = w / sqrt(d) with w = e2 - (b/a) e1, d = c - b^2/a. Differentiating,
        #   d r1 = (de1 - (e1/a) da/2) / sqrt(a) = K1 / sqrt(a)
        #   d r2 = (de2 - (b/a) K1 - t (db - (b/a) da/2) + m dc/2) / sqrt(d),  m = -w/d, t = e1/a + m b/a
        with np.errstate(divide="ignore", invalid="ignore"):
            isa = 1.0 / np.sqrt(a)
            g = 1.0 / np.sqrt(d)
            e1a = e1 / a
            r = np.empty((2, N))
            np.multiply(e1, isa, out=r[0])
            np.multiply(w, g, out=r[1])
            m = -w / d
            t = e1a + m * ba
            J = np.empty((2, 9, N))
            K1 = De1 - e1a * Da
            np.multiply(K1, isa, out=J[0])
            K2 = Db - ba * Da
            K2 *= t
            K2 += ba * K1
            np.subtract(De2, K2, out=J[1])
            J[1] += m * Dc
            J[1] *= g
        return r, J


class HomographyTerms(HomographyTerm):
    """The homography residuals of several planes' point sets at once, each with its own H.

    The points of all planes are stacked (plane g at columns ``slices[g]``); ``residuals(Hs)`` and
    ``linearize(Hs)`` take the planes' matrices Hs (n, 3, 3) and give r (2, N) and J (2, 9, N) for
    every point, J by the vec of that point's own H. Only the quantities linear in H are computed
    per plane (one product with a precomputed map for planes of at most PRECOMPUTE_MAX_POINTS
    points); the Sampson weighting and its derivative run once over all points, so a pair with n
    planes costs one set of vectorized operations instead of n (measured at 3 planes of 100 points:
    68 us against 127 us per linearization, 17 against 30 us per evaluation).
    """

    def __init__(self, x1s: list, x2s: list, precompute=None):
        sizes = [len(a) for a in x1s]
        ends = np.cumsum([0] + sizes)
        self.slices = [slice(int(a), int(b)) for a, b in zip(ends[:-1], ends[1:])]
        super().__init__(np.concatenate(x1s).reshape(-1, 2), np.concatenate(x2s).reshape(-1, 2), precompute=False)
        use = [(n <= PRECOMPUTE_MAX_POINTS if precompute is None else bool(precompute)) for n in sizes]
        self._maps = [HomographyTerm._res_map(self._group(sl)).reshape(9, -1) if u else None
                      for sl, u in zip(self.slices, use)]

    def _res_lin(self, Hs):
        lin = np.empty((7, len(self.u)))
        for H, sl, R in zip(Hs, self.slices, self._maps):
            if R is None:
                lin[:, sl] = HomographyTerm._res_direct(self._group(sl), H)
            else:
                lin[:, sl] = (H.reshape(9) @ R).reshape(7, -1)
        return lin

    def _group(self, sl):
        """A view of one plane's columns with the attributes HomographyTerm's formulas read (X1, u,
        v), for its map and its direct evaluation; no copy, no caches."""
        g = HomographyTerm.__new__(HomographyTerm)
        g.X1, g.u, g.v = self.X1[:, sl], self.u[sl], self.v[sl]
        return g


def epipolar_residuals(F: np.ndarray, x1: np.ndarray, x2: np.ndarray, jacobian: bool = False):
    """Signed Sampson residuals (N,) of x2^T F x1 = 0, and optionally d r / d vec(F), (N, 9)."""
    term = EpipolarTerm(x1, x2, precompute=False)  # one evaluation: the maps would not pay off
    if not jacobian:
        return term.residuals(F)
    r, J = term.linearize(F)
    return r, J.T


def homography_residuals(H: np.ndarray, x1: np.ndarray, x2: np.ndarray, jacobian: bool = False):
    """Whitened Sampson residuals (N, 2) of x2 ~ H x1, and optionally d r / d vec(H), (N, 2, 9)."""
    term = HomographyTerm(x1, x2, precompute=False)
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


def sampson_H_stack(H: np.ndarray, X1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Sampson errors (15) (K, n) of K homographies H (K, 3, 3) at n matches: X1 (n, 3) homogeneous
    with last coordinate 1, x2 (n, 2), one frame; NaN or a tiny negative value where H is degenerate
    at a match (J J^T singular).

    eps = the first two rows of [x2]_x H x1, J = d eps / d (x1, y1, u, v) with rows (p1, p2, 0, h3) and
    (q1, q2, -h3, 0), S = eps^T (J J^T)^-1 eps by the Schur complement, written for many hypotheses at
    once with few temporaries (RANSAC scores thousands of them).
    """
    H = np.asarray(H, dtype=float)
    K, n = len(H), len(X1)
    return sampson_H_stack_into(H, X1, x2, np.empty((K, n)), np.empty((STACK_WORK, K * n)), np.empty((K, 3, n)))


#: rows of the work array of :func:`sampson_H_stack_into`
STACK_WORK = 10


def sampson_H_stack_into(H: np.ndarray, X1: np.ndarray, x2: np.ndarray, out: np.ndarray, work: np.ndarray,
                         h: np.ndarray) -> np.ndarray:
    """:func:`sampson_H_stack` (H a float array) into ``out`` (K, n), with every temporary in given
    float64 arrays: ``work`` (STACK_WORK, >= K n) and ``h`` (K, 3, n), C-contiguous; returns ``out``.
    The same operations in the same order (the same values): callers that score many blocks of
    hypotheses reuse the arrays instead of taking fresh memory for each block."""
    K, n = len(H), len(X1)
    E2, P1, P2, Q1, Q2, HH, T, A, B, C = (work[i, :K * n].reshape(K, n) for i in range(STACK_WORK))
    E1 = out
    u, v = x2[:, 0], x2[:, 1]
    np.matmul(H, X1.T, out=h)  # (K, 3, n)
    h1, h2, h3 = h[:, 0], h[:, 1], h[:, 2]
    e1 = np.multiply(v, h3, out=E1)
    e1 -= h2
    e2 = np.multiply(u, h3, out=E2)
    np.subtract(h1, e2, out=e2)
    H20, H21 = H[:, 2, 0:1], H[:, 2, 1:2]
    p1 = np.multiply(v, H20, out=P1)
    p1 -= H[:, 1, 0:1]
    p2 = np.multiply(v, H21, out=P2)
    p2 -= H[:, 1, 1:2]
    q1 = np.multiply(u, H20, out=Q1)
    np.subtract(H[:, 0, 0:1], q1, out=q1)
    q2 = np.multiply(u, H21, out=Q2)
    np.subtract(H[:, 0, 1:2], q2, out=q2)
    hh = np.multiply(h3, h3, out=HH)
    a = np.multiply(p1, p1, out=A)
    a += np.multiply(p2, p2, out=T)
    a += hh
    b = np.multiply(p1, q1, out=B)
    b += np.multiply(p2, q2, out=T)
    c = np.multiply(q1, q1, out=C)
    c += np.multiply(q2, q2, out=T)
    c += hh
    with np.errstate(divide="ignore", invalid="ignore"):
        ba = np.divide(b, a, out=P1)
        w = np.multiply(ba, e1, out=P2)
        np.subtract(e2, w, out=w)
        e1 *= e1
        e1 /= a
        b *= ba
        np.subtract(c, b, out=c)
        w *= w
        w /= c
        e1 += w
    return e1


def sampson_H_batch(Hs: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Sampson errors (15) (K, N) of K homographies Hs (K, 3, 3) at the same N points x1, x2 (N, 2).

    Row k equals ``sampson_H(Hs[k], x1, x2)``; NaN or a tiny negative value where H is degenerate at a
    point (J J^T singular). :func:`sampson_H_stack` with the points made homogeneous.
    """
    return sampson_H_stack(np.asarray(Hs, dtype=float), np.column_stack([x1, np.ones(len(x1))]), x2)
