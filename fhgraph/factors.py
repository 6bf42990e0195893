"""The one place that builds GTSAM factors.

Variables (keys from :class:`Keys`, never assembled by hand):

* ``e``: the epipole e2 in view 2, a ``gtsam.Unit3`` (2-dof tangent space, basis ``Unit3.basis()``);
* ``R``: the 2x3 matrix of eq. (7), a 6-vector (rows other than j, row-major) - reduced form;
* ``A``: the 3x3 matrix of eqs. (3, 4), a 9-vector (row-major) - full form;
* ``v(k)``: v_k of eq. (9) or vbar_k of eq. (3), a 3-vector, one per plane (by plane position k);
* ``h(k)``: a free homography vec(H_k), a 9-vector - the separate ("LM") estimate of a plane.

Factors are thin wrappers (``gtsam.CustomFactor``) around the batched numpy residuals of
:mod:`fhgraph.geometry.sampson`; one factor holds all points of one kind (the points on no plane, or
the points of one plane), its Jacobians are analytic and vectorized and only filled when GTSAM asks.
The factors of a pair's planes share one stacked evaluation (:func:`homography_factors`); the
residual terms are built by the caller (:meth:`fhgraph._graph.PairProblem.terms`) and may serve
several graphs.
A factor with more than COMPRESS_MIN_ROWS residual rows hands GTSAM an equivalent square system
(the same cost and normal equations) instead of one row per point residual.
All residuals are computed in the common-scale normalized frame (see
:func:`fhgraph.geometry.common_scale_transforms`) with an isotropic noise model of sigma * s.
"""

from __future__ import annotations

from functools import partial

import gtsam
import numpy as np

from .geometry import parameterization as par
from .geometry.sampson import EpipolarTerm, HomographyTerm, HomographyTerms

__all__ = [
    "Keys",
    "Model",
    "epipolar_factor",
    "homography_factors",
    "free_homography_factor",
    "linear_gauge_factor",
    "reduced_gauge",
    "full_gauge",
    "free_homography_gauge",
    "epipole_prior_factor",
    "homography_prior_factor",
]


class Keys:
    """GTSAM keys of one view pair's variables (pair index ``pair`` for linked graphs)."""

    def __init__(self, pair: int = 0):
        self.pair = int(pair)
        self.e = gtsam.symbol("e", self.pair)
        self.R = gtsam.symbol("r", self.pair)
        self.A = gtsam.symbol("a", self.pair)

    def v(self, k: int) -> int:
        """Key of v_k (reduced) or vbar_k (full) for the plane at position k."""
        return gtsam.symbol("v", self.pair * 100_000 + int(k))

    def h(self, k: int) -> int:
        """Key of the free homography of the plane at position k (separate estimates)."""
        return gtsam.symbol("h", self.pair * 100_000 + int(k))


# skew(E_i) for the unit vectors E_i: [b]_x M = sum_i b_i (_GEN[i] @ M)
_GEN = np.array([par.skew(np.eye(3)[i]) for i in range(3)])
_GEN.flags.writeable = False
_EYE3 = np.eye(3)
_EYE9T = np.eye(9)
_EYE9T.flags.writeable = False


class Model:
    """F and H_k of one pair from GTSAM values, with Jacobians in each variable's tangent space.

    ``F_lin`` / ``H_lin`` give the matrix and the transposed Jacobians of its vec (row-major) with
    respect to all of the factor's variables stacked, (sum of tangent dims, 9), as the factors use
    them; ``F`` / ``H`` give the same as a list of (9, dim) blocks, one per key.
    """

    def __init__(self, keys: Keys, parameterization: str, j: int):
        self.keys = keys
        self.full = parameterization == "full"
        self.j = int(j)
        self.mkey = keys.A if self.full else keys.R
        self.mdim = 9 if self.full else 6
        # transposed d vec(A) / d (A or R): rows of the identity for the entries that are parameters
        self._dA_T = _EYE9T if self.full else np.ascontiguousarray(par._selection(self.j).T)
        self._rsl = (slice(1, 3), slice(0, 3, 2), slice(0, 2))[self.j]  # the rows other than j

    def F_keys(self) -> list[int]:
        return [self.keys.e, self.mkey]

    def H_keys(self, k: int) -> list[int]:
        return [self.keys.e, self.mkey, self.keys.v(k)]

    def _A(self, values):
        return self._A_of(values.atVector(self.mkey))

    def _A_of(self, M):
        if self.full:
            return M.reshape(3, 3)
        A = np.zeros((3, 3))
        A[self._rsl] = M.reshape(2, 3)
        return A

    def F_lin(self, values: gtsam.Values, jac: bool):
        u = values.atUnit3(self.keys.e)
        e = u.point3()
        A = self._A(values)
        E = par.skew(e)
        F = E @ A
        if not jac:
            return F, None
        Dt = np.empty((2 + self.mdim, 9))
        Dt[:2] = u.basis().T @ (_GEN @ A).reshape(3, 9)  # vec([b]_x A) for the basis vectors b
        S = E if self.full else E[:, self._rsl]
        # vec([e]_x A) = kron([e]_x, I3) vec(A), restricted to the parameter rows of A
        Dt[2:] = (S.T[:, None, :, None] * _EYE3[None, :, None, :]).reshape(self.mdim, 9)
        return F, Dt

    def H_lin(self, values: gtsam.Values, k: int, jac: bool):
        u = values.atUnit3(self.keys.e)
        e = u.point3()
        v = values.atVector(self.keys.v(k))
        H = self._A(values) - e[:, None] * v
        return H, (self.H_Dt(u, e, v) if jac else None)

    def H_Dt(self, u: gtsam.Unit3, e: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The transposed Jacobian (5 + mdim, 9) of vec(H) = vec(A - e v^T) by (e, R or A, v)."""
        m = self.mdim
        Dt = np.empty((5 + m, 9))
        Dt[:2] = (u.basis().T[:, :, None] * -v).reshape(2, 9)  # vec(-b v^T)
        Dt[2:2 + m] = self._dA_T
        Dt[2 + m:] = (_EYE3[:, None, :] * -e[None, :, None]).reshape(3, 9)  # vec(-e v^T) by v
        return Dt

    def _blocks(self, Dt, dims):
        out, i = [], 0
        for d in dims:
            out.append(Dt[i:i + d].T)
            i += d
        return out

    def F(self, values: gtsam.Values, jac: bool):
        F, Dt = self.F_lin(values, jac)
        return F, (None if Dt is None else self._blocks(Dt, (2, self.mdim)))

    def H(self, values: gtsam.Values, k: int, jac: bool):
        H, Dt = self.H_lin(values, k, jac)
        return H, (None if Dt is None else self._blocks(Dt, (2, self.mdim, 3)))


#: A data factor with more residual rows than this gives GTSAM an equivalent square system instead of
#: its rows (see :func:`_compressed`): GTSAM's copying, whitening and elimination of the rows costs
#: about 0.7 us per row and linearization (measured: 72 ms of a 190 ms estimate at 100,000 matches),
#: the Gram matrix that replaces them a fraction of that; below, the extra eigendecomposition costs
#: more than it saves (measured: 5% slower at 250-500 rows per factor, even at 500-1000, 6% faster at
#: 1000-2000, 21% at 25,000-50,000).
COMPRESS_MIN_ROWS = 1000


def _assign(H, Dt, Jt, dims):
    """GTSAM's Jacobian blocks (rows x dim, column-major views) from Dt (dims, 9) and Jt (9, rows)."""
    full = Dt @ Jt
    i = 0
    for n, d in enumerate(dims):
        H[n] = full[i:i + d].T
        i += d


def _compressed(H, Dt, G, dims):
    """An equivalent square system for GTSAM: blocks of W_J into H, returns w_r.

    G (10, 10) is the Gram matrix of [J; r^T] in the space of vec(M) (J (9, rows) the Jacobian by
    vec(M), r the residual rows). With K = diag(Dt, 1) the Gram matrix of [J_p; r^T] by the factor's
    tangent space (J_p = Dt J) is K G K^T; any W = [W_J, w_r] with W^T W = K G K^T (here from its
    eigendecomposition) gives |w_r + W_J d|^2 = |r + J_p^T d|^2 for every step d. So the cost
    (|w_r| = |r|), the Gauss-Newton system and the linearized cost change that LM uses, and the
    information that ``gtsam.Marginals`` sees, are those of the rows themselves.
    """
    p = Dt.shape[0]
    K = np.zeros((p + 1, 10))
    K[:p, :9] = Dt
    K[p, 9] = 1.0
    lam, U = np.linalg.eigh(K @ G @ K.T)
    W = np.sqrt(np.maximum(lam, 0.0))[:, None] * U.T
    i = 0
    for n, d in enumerate(dims):
        H[n] = W[:, i:i + d]
        i += d
    return W[:, p]


def _norm_only(r: np.ndarray, p: int) -> np.ndarray:
    """A (p + 1)-vector with the norm of r: the compressed factor's error away from linearization."""
    out = np.zeros(p + 1)
    out[0] = np.sqrt(np.vdot(r, r))
    return out


def _epipolar_error(model: Model, term: EpipolarTerm, weights, compress, this, values, H):
    want = H is not None
    F, Dt = model.F_lin(values, want)
    if not want:
        r = term.residuals(F)
        r = r if weights is None else r * weights
        return _norm_only(r, 2 + model.mdim) if compress else r
    r, J = term.linearize(F)  # J (9, N)
    if weights is not None:
        r = r * weights
        J = J * weights
    if compress:
        A = np.vstack([J, r])
        return _compressed(H, Dt, A @ A.T, (2, model.mdim))
    _assign(H, Dt, J, (2, model.mdim))
    return r


def _homography_error(evaluate, term: HomographyTerm, weights, dims, compress, this, values, H):
    want = H is not None
    Hm, Dt = evaluate(values, want)
    if not want:  # r (2, N): residual rows ordered first components, then second
        return _homography_rows(term.residuals(Hm), None, None, weights, dims, compress, None)
    r, J = term.linearize(Hm)  # (2, 9, N)
    return _homography_rows(r, J, Dt, weights, dims, compress, H)


def _homography_rows(r, J, Dt, weights, dims, compress, H):
    """A homography factor's error rows from r (2, N) and, when GTSAM asks (H not None), its
    Jacobian blocks from J (2, 9, N) = d r / d vec(H) and Dt (dims, 9) = d vec(H) / d variables."""
    if H is None:
        r = (r if weights is None else r * weights).ravel()
        return _norm_only(r, sum(dims)) if compress else r
    if weights is not None:
        r = r * weights
        J = J * weights
    if compress:
        A = np.empty((2, 10, r.shape[1]))
        A[:, :9], A[:, 9] = J, r
        return _compressed(H, Dt, A[0] @ A[0].T + A[1] @ A[1].T, dims)
    _assign(H, Dt, J.transpose(1, 0, 2).reshape(9, -1), dims)
    return r.ravel()


def _noise(rows: int, dim: int, sigma: float):
    """(noise model, compress?) of a data factor with ``rows`` residual rows on ``dim`` tangent dims."""
    compress = rows > COMPRESS_MIN_ROWS
    return gtsam.noiseModel.Isotropic.Sigma(dim + 1 if compress else rows, sigma), compress


def epipolar_factor(model: Model, term: EpipolarTerm, sigma: float, weights=None):
    """Sampson epipolar residuals (14) of the N points of ``term`` (normalized frame), one factor.

    ``weights`` (N,) multiplies each point's residual (square roots of IRLS weights); it is read at
    every evaluation, so it may be updated in place between solves. Above COMPRESS_MIN_ROWS points
    the factor's rows are an equivalent square system (:func:`_compressed`), not one per point.
    A term may serve several graphs (it only caches values keyed by F).
    """
    noise, compress = _noise(len(term), 2 + model.mdim, sigma)
    return gtsam.CustomFactor(noise, model.F_keys(), partial(_epipolar_error, model, term, weights, compress))


class _Planes:
    """The homography terms (15) of a group of planes of a pair, evaluated together for their factors.

    GTSAM evaluates and linearizes every factor of a graph at the same values, one factor after the
    other; the first plane factor called there computes the residuals (and Jacobians by vec(H_k)) of
    every plane in one stacked pass (:class:`HomographyTerms`), the others take their columns. Each
    factor checks that the values of its own variables (e2, R or A, its v_k) are those of the stored
    pass, so a factor never sees another point's numbers, whatever the order of calls. The pass is
    stored as one tuple, so a factor called from another thread sees a consistent state.
    """

    def __init__(self, model: Model, ks: list, term: HomographyTerms):
        self.model, self.term = model, term
        self._ekey, self._mkey = model.keys.e, model.mkey
        self._vkeys = [model.keys.v(k) for k in ks]
        self._pass = None  # (bytes of e2 and R or A, [bytes of v_k per plane], r, J or None)

    def get(self, values: gtsam.Values, g: int, want: bool):
        """(r (2, N_g), J (2, 9, N_g), Dt) of the plane at position g of the group (J, Dt None
        unless ``want``), at ``values``."""
        u = values.atUnit3(self._ekey)
        e = u.point3()
        M = values.atVector(self._mkey)
        vg = values.atVector(self._vkeys[g])
        tag = e.tobytes() + M.tobytes()
        p = self._pass
        if p is None or p[0] != tag or p[1][g] != vg.tobytes() or (want and p[3] is None):
            V = np.array([vg if i == g else values.atVector(key) for i, key in enumerate(self._vkeys)])
            Hs = self.model._A_of(M)[None] - e[None, :, None] * V[:, None, :]
            r, J = self.term.linearize(Hs) if want else (self.term.residuals(Hs), None)
            # a plane alone never reuses its Jacobian: not kept (it is the largest array)
            p = self._pass = (tag, [v.tobytes() for v in V], r, J if len(V) > 1 else None)
        else:
            J = p[3]
        sl = self.term.slices[g]
        if not want:
            return p[2][:, sl], None, None
        return p[2][:, sl], J[:, :, sl], self.model.H_Dt(u, e, vg)


def _plane_error(planes: _Planes, g, weights, dims, compress, this, values, H):
    r, J, Dt = planes.get(values, g, H is not None)
    return _homography_rows(r, J, Dt, weights, dims, compress, H)


def homography_factors(model: Model, term: HomographyTerms, ks: list, sigma: float, weights=None) -> list:
    """Sampson homography residuals (15), one factor per plane of ``term`` (its groups of points, in
    order), for the planes at positions ``ks`` (their v_k). ``weights``: None or, per plane, None or
    (N_k,) square roots of IRLS weights (read at every evaluation). Each factor has 2 rows per point
    (above COMPRESS_MIN_ROWS rows an equivalent square system); the factors of one call share the
    evaluation of their residuals (:class:`_Planes`)."""
    if len(ks) != len(term.slices):
        raise ValueError(f"ks: expected one plane position per plane of the term ({len(term.slices)}), got {len(ks)}")
    weights = [None] * len(ks) if weights is None else list(weights)
    dims = (2, model.mdim, 3)
    shared = _Planes(model, ks, term)
    out = []
    for g, (k, sl, w) in enumerate(zip(ks, term.slices, weights)):
        noise, compress = _noise(2 * (sl.stop - sl.start), sum(dims), sigma)
        out.append(gtsam.CustomFactor(noise, model.H_keys(k), partial(_plane_error, shared, g, w, dims, compress)))
    return out


def free_homography_factor(key: int, term: HomographyTerm, sigma: float, weights=None):
    """Sampson residuals (15) of the points of ``term`` for a free homography vec(H) (9-vector
    variable ``key``)."""
    noise, compress = _noise(2 * len(term), 9, sigma)

    def evaluate(values, want):
        return values.atVector(key).reshape(3, 3), (_EYE9T if want else None)

    return gtsam.CustomFactor(noise, [key], partial(_homography_error, evaluate, term, weights, (9,), compress))


def _linear_error(blocks, d, this, values, H):
    r = -d.copy()
    for key, C in blocks:
        r += C @ values.atVector(key)
    if H is not None:
        for i, (_, C) in enumerate(blocks):
            H[i] = C
    return r


def linear_gauge_factor(blocks: list[tuple[int, np.ndarray]], d: np.ndarray, sigma: float):
    """Gauge prior sum_b C_b theta_b = d on vector variables, with noise sigma per row.

    With exactly one row per gauge freedom and rows not orthogonal to the gauge directions, the value
    of sigma does not change the minimizer of the data terms, nor the covariance of anything that
    does not depend on the gauge (F, H_k, e2, transferred points): the data cannot tell points of a
    gauge orbit apart, so the prior only picks one of them. (A ``noiseModel.Constrained`` row was
    measured to give wrong marginals in gtsam 4.3 for multi-dimensional variables, so a Gaussian row
    with a sigma comparable to the data's is used.)

    On up to three variables it is GTSAM's own linear factor (a ``JacobianFactor`` in a
    ``LinearContainerFactor`` linearized at zero, exact because the prior is linear), so the solver
    calls no Python for it; on more (a gauge direction spanning every plane) a ``CustomFactor``.
    """
    d = np.atleast_1d(np.asarray(d, dtype=float))
    noise = gtsam.noiseModel.Isotropic.Sigma(len(d), sigma)
    blocks = [(k, np.atleast_2d(np.asarray(C, dtype=float))) for k, C in blocks]
    blocks = [(k, C) for k, C in blocks if np.any(C)] or blocks[:1]
    if len(blocks) > 3:
        return gtsam.CustomFactor(noise, [k for k, _ in blocks], partial(_linear_error, blocks, d))
    at = gtsam.Values()
    args = []
    for k, C in blocks:
        at.insert(k, np.zeros(C.shape[1]))
        args += [k, C]
    return gtsam.LinearContainerFactor(gtsam.JacobianFactor(*args, d, noise), at)


def reduced_gauge(keys: Keys, R0: np.ndarray, v0: list[np.ndarray], sigma: float, direction=None):
    """Fix the one gauge of the reduced form with e2 on the sphere: (R, v_k) -> (s R, s v_k).

    One row c^T (R, v_1, ..., v_n) = c^T theta_0; by default c = (R_0 / |R_0|, 0, ..., 0), which
    involves R alone (any ``direction`` c with c^T theta_0 != 0 fixes the same gauge; tests use that).
    """
    theta0 = np.concatenate([np.asarray(R0)] + [np.asarray(v) for v in v0])
    if direction is None:
        c = np.zeros(len(theta0))
        c[:6] = theta0[:6] / np.linalg.norm(theta0[:6])
    else:
        c = np.asarray(direction, dtype=float)
    blocks = [(keys.R, c[:6])] + [(keys.v(k), c[6 + 3 * k: 9 + 3 * k]) for k in range(len(v0))]
    return linear_gauge_factor(blocks, np.array([c @ theta0]), sigma)


def full_gauge(keys: Keys, e0: np.ndarray, A0: np.ndarray, sigma: float):
    """Fix the four gauges of the full form with e2 on the sphere: eta of eq. (6) and the scale.

    Rows: e0^T A = e0^T A0 (3 rows, the eta-shift A -> A + e2 eta^T, vbar -> vbar + eta) and
    vec(A0)^T vec(A) = |A0|^2 (1 row, the scale (A, vbar) -> (s A, s vbar)); e0, A0 the initial values.
    """
    A0 = np.asarray(A0).reshape(3, 3)
    C = np.vstack([np.kron(e0.reshape(1, 3), np.eye(3)), A0.ravel() / np.linalg.norm(A0)])
    return linear_gauge_factor([(keys.A, C)], C @ A0.ravel(), sigma)


def free_homography_gauge(key: int, h0: np.ndarray, sigma: float):
    """Fix the scale of a free homography: h0^T h = |h0|^2 (one row, h0 normalized)."""
    c = np.asarray(h0, dtype=float).ravel()
    c = c / np.linalg.norm(c)
    return linear_gauge_factor([(key, c[None, :])], np.array([c @ np.asarray(h0).ravel()]), sigma)


def _dehomogenize(y: np.ndarray):
    """(M, 2) points and their (M, 2, 3) Jacobians from (M, 3) homogeneous y."""
    w = y[:, 2]
    p = y[:, :2] / w[:, None]
    J = np.zeros((len(y), 2, 3))
    J[:, 0, 0] = 1.0 / w
    J[:, 1, 1] = 1.0 / w
    J[:, :, 2] = -p / w[:, None]
    return p, J


def _epipole_prior_error(keys, iT2, mean, homogeneous, this, values, H):
    u = values.atUnit3(keys.e)
    w = iT2 @ u.point3()
    if homogeneous:
        n = np.linalg.norm(w)
        q = w / n
        sgn = 1.0 if q @ mean >= 0 else -1.0
        B = gtsam.Unit3(mean).basis()
        r = sgn * (B.T @ q)
        if H is not None:
            H[0] = sgn * B.T @ ((np.eye(3) - np.outer(q, q)) / n) @ iT2 @ u.basis()
        return r
    p, J = _dehomogenize(w[None])
    if H is not None:
        H[0] = J[0] @ iT2 @ u.basis()
    return p[0] - mean


def epipole_prior_factor(keys: Keys, T2: np.ndarray, mean: np.ndarray, cov: np.ndarray, homogeneous: bool):
    """Prior on e2: pixel position (2,) with covariance (2, 2) px^2, or a homogeneous pixel-frame
    direction (3,) with covariance (2, 2) in the tangent basis ``gtsam.Unit3(mean).basis()``.

    The variable e lives in the normalized frame of view 2; T2 maps pixels to that frame.
    """
    iT2 = np.linalg.inv(T2)
    noise = gtsam.noiseModel.Gaussian.Covariance(np.asarray(cov, dtype=float))
    mean = np.asarray(mean, dtype=float)
    if homogeneous:
        mean = mean / np.linalg.norm(mean)
    return gtsam.CustomFactor(noise, [keys.e], partial(_epipole_prior_error, keys, iT2, mean, homogeneous))


def _homography_prior_error(evaluate, T1, iT2, x, target, this, values, H):
    Hn, dH = evaluate(values, H is not None)
    Hp = iT2 @ Hn @ T1
    X = np.column_stack([x, np.ones(len(x))])
    p, J = _dehomogenize(X @ Hp.T)
    r = (p - target).ravel()
    if H is not None:
        # d y / d vec(Hp): J_i (2x3) times d(Hp x)/d vec(Hp) = kron(I3, x^T)
        dy = np.einsum("mab,mc->mabc", J, X).reshape(len(x) * 2, 9)
        dy = dy @ np.kron(iT2, T1.T)  # d vec(Hp) / d vec(Hn)
        for i, D in enumerate(dH):
            H[i] = dy @ D
    return r


def homography_prior_factor(keys_list, evaluate, T1, T2, corners: np.ndarray, H_prior: np.ndarray, sigma: float):
    """Prior on a plane's homography: the transfers of ``corners`` (M, 2) of view 1 by H lie within
    sigma pixels (isotropic, independent) of their transfers by ``H_prior`` (pixels)."""
    X = np.column_stack([corners, np.ones(len(corners))])
    y = X @ np.asarray(H_prior, dtype=float).T
    target = y[:, :2] / y[:, 2:3]
    noise = gtsam.noiseModel.Isotropic.Sigma(2 * len(corners), sigma)
    return gtsam.CustomFactor(noise, keys_list, partial(_homography_prior_error, evaluate, T1, np.linalg.inv(T2),
                                                        np.asarray(corners, dtype=float), target))


# -- links between view pairs (fhgraph.viewgraph) ------------------------------------------------

class PixelModel:
    """A pair's F and H_k in pixels, with Jacobians with respect to that pair's variables."""

    def __init__(self, model: Model, T1: np.ndarray, T2: np.ndarray):
        self.model = model
        self.T1, self.T2 = T1, T2
        self.iT2 = np.linalg.inv(T2)
        self.KF = par.kron_I3(T2.T) @ np.kron(np.eye(3), T1.T)  # vec(T2^T F T1) = KF vec(F)
        self.KH = par.kron_I3(self.iT2) @ np.kron(np.eye(3), T1.T)  # vec(T2^-1 H T1) = KH vec(H)

    def F_lin(self, values, jac: bool):
        """(F in pixels, the transposed Jacobian of its vec by F_keys() stacked, (dims, 9))."""
        F, Dt = self.model.F_lin(values, jac)
        return self.T2.T @ F @ self.T1, (None if Dt is None else Dt @ self.KF.T)

    def H_lin(self, values, k: int, jac: bool):
        """(H in pixels, the transposed Jacobian of its vec by all of H_keys(k) stacked, (dims, 9))."""
        H, Dt = self.model.H_lin(values, k, jac)
        return self.iT2 @ H @ self.T1, (None if Dt is None else Dt @ self.KH.T)


def _by_outer(J: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """(2M, 9) rows J_m[a] (x) Z_m: d pi_a / d vec(M) for pi(M z_m) with J_m = d pi / d (M z_m)."""
    return (J[:, :, :, None] * Z[:, None, None, :]).reshape(-1, 9)


def _assign_links(H, parts, dims, slots):
    """GTSAM's Jacobian blocks of a link from (G, A) per pair: A (rows, 9) = d r / d vec(M) of the
    pair's matrix M, G (dims, 9) = d vec(M) / d (its variables) transposed; ``dims`` lists each
    pair's (key, tangent dim) in G's order; blocks of a key in several pairs add up."""
    blocks = {}
    for (G, A), keys in zip(parts, dims):
        B = A @ G.T  # (rows, sum of the pair's tangent dims)
        i = 0
        for key, d in keys:
            blocks[key] = blocks.get(key, 0) + B[:, i:i + d]
            i += d
    for n, key in enumerate(slots):
        H[n] = blocks[key]


def _composition_error(pm_ij, k_ij, pm_jk, k_jk, pm_ik, k_ik, X, slots, dims, this, values, H):
    want = H is not None
    Hij, Gij = pm_ij.H_lin(values, k_ij, want)
    Hjk, Gjk = pm_jk.H_lin(values, k_jk, want)
    Hik, Gik = pm_ik.H_lin(values, k_ik, want)
    Y = X @ Hij.T  # H_ij x, homogeneous in view j
    yd, Jd = _dehomogenize(X @ Hik.T)  # directly to view k
    yc, Jc = _dehomogenize(Y @ Hjk.T)  # through view j: H_jk H_ij x
    r = (yd - yc).ravel()
    if want:
        # d r / d vec(H_ik) = Jd (x) x; d r / d vec(H_jk) = -Jc (x) y; d r / d vec(H_ij) = -(Jc H_jk) (x) x
        _assign_links(H, ((Gik, _by_outer(Jd, X)), (Gjk, -_by_outer(Jc, Y)), (Gij, -_by_outer(Jc @ Hjk, X))),
                      dims, slots)
    return r


def homography_composition_factor(pm_ij: PixelModel, k_ij: int, pm_jk: PixelModel, k_jk: int, pm_ik: PixelModel,
                                  k_ik: int, x: np.ndarray, sigma: float):
    """Link H_ik ~ H_jk H_ij for one plane: the points x (M, 2) of view i transferred directly by
    H_ik and through view j by H_jk H_ij land at the same place in view k (residual in pixels,
    isotropic noise sigma). A constraint between the three pairs' models, not a new measurement."""
    slots = []
    for key in pm_ij.model.H_keys(k_ij) + pm_jk.model.H_keys(k_jk) + pm_ik.model.H_keys(k_ik):
        if key not in slots:
            slots.append(key)

    def keys_dims(pm, k):  # (key, tangent dim) of the pair's H_k variables, in H_keys order
        return list(zip(pm.model.H_keys(k), (2, pm.model.mdim, 3)))

    dims = (keys_dims(pm_ik, k_ik), keys_dims(pm_jk, k_jk), keys_dims(pm_ij, k_ij))
    X = np.column_stack([np.asarray(x, dtype=float), np.ones(len(x))])
    noise = gtsam.noiseModel.Isotropic.Sigma(2 * len(x), sigma)
    return gtsam.CustomFactor(noise, slots, partial(_composition_error, pm_ij, k_ij, pm_jk, k_jk, pm_ik, k_ik, X,
                                                    slots, dims))


def _skews(L: np.ndarray) -> np.ndarray:
    """(M, 3, 3) cross-product matrices [l]_x of the rows of L (M, 3)."""
    S = np.zeros((len(L), 3, 3))
    S[:, 0, 1], S[:, 0, 2], S[:, 1, 2] = -L[:, 2], L[:, 1], -L[:, 0]
    S[:, 1, 0], S[:, 2, 0], S[:, 2, 1] = L[:, 2], -L[:, 1], L[:, 0]
    return S


def transfer_whitening(Fik: np.ndarray, Fjk: np.ndarray, xi, xj) -> np.ndarray:
    """(M, 2, 2) matrices W with W^T W = (A A^T + B B^T + I)^-1: the transfer residual's noise, in
    units of the points' sigma, from the noise of x_i (A = d x_k / d x_i), x_j (B) and x_k (I)."""
    Xi = np.column_stack([xi, np.ones(len(xi))])
    Xj = np.column_stack([xj, np.ones(len(xj))])
    l1, l2 = Xi @ Fik.T, Xj @ Fjk.T
    S1, S2 = _skews(l1), _skews(l2)
    p, Jp = _dehomogenize((S1 @ l2[:, :, None])[:, :, 0])  # l1 x l2
    # d y / d x_i = -[l2]_x F_ik[:, :2]; d y / d x_j = [l1]_x F_jk[:, :2]
    A = Jp @ -(S2 @ Fik[:, :2])
    B = Jp @ (S1 @ Fjk[:, :2])
    C = A @ np.swapaxes(A, 1, 2) + B @ np.swapaxes(B, 1, 2) + np.eye(2)
    L = np.linalg.cholesky(np.linalg.inv(C))  # L L^T = C^-1, so W = L^T
    return np.swapaxes(L, 1, 2)


def _transfer_error(pm_ik, pm_jk, Xi, Xj, xk, W, slots, dims, this, values, H):
    want = H is not None
    Fik, Gik = pm_ik.F_lin(values, want)
    Fjk, Gjk = pm_jk.F_lin(values, want)
    l1, l2 = Xi @ Fik.T, Xj @ Fjk.T  # epipolar lines in view k
    S1, S2 = _skews(l1), _skews(l2)
    p, Jp = _dehomogenize((S1 @ l2[:, :, None])[:, :, 0])  # l1 x l2
    r = (W @ (p - xk)[:, :, None]).ravel()
    if want:
        # d y = d l1 x l2 + l1 x d l2 = -[l2]_x d l1 + [l1]_x d l2, with d l1 = (I (x) x_i^T) d vec(F_ik)
        Jw = W @ Jp
        _assign_links(H, ((Gik, _by_outer(-(Jw @ S2), Xi)), (Gjk, _by_outer(Jw @ S1, Xj))), dims, slots)
    return r


def epipolar_transfer_factor(pm_ik: PixelModel, pm_jk: PixelModel, xi, xj, xk, sigma: float, W=None):
    """Link by epipolar transfer (as GTSAM's TransferFactor): the point of view k predicted from its
    matches in views i and j, (F_ik x_i) x (F_jk x_j), against the observed x_k, pixels.

    ``W`` (M, 2, 2) whitens each point's residual for the noise of all three observations (see
    :func:`transfer_whitening`; fixed, computed once from initial F's); None = identity."""
    if W is None:
        W = np.broadcast_to(np.eye(2), (len(xi), 2, 2))
    slots = []
    for key in pm_ik.model.F_keys() + pm_jk.model.F_keys():
        if key not in slots:
            slots.append(key)
    dims = tuple(list(zip(pm.model.F_keys(), (2, pm.model.mdim))) for pm in (pm_ik, pm_jk))
    Xi = np.column_stack([np.asarray(xi, float), np.ones(len(xi))])
    Xj = np.column_stack([np.asarray(xj, float), np.ones(len(xj))])
    noise = gtsam.noiseModel.Isotropic.Sigma(2 * len(xi), sigma)
    return gtsam.CustomFactor(noise, slots, partial(_transfer_error, pm_ik, pm_jk, Xi, Xj, np.asarray(xk, float),
                                                    np.asarray(W, float), slots, dims))
