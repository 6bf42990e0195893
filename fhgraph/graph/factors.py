"""The GTSAM factors of a view pair: data (Sampson residuals), gauge priors and user priors.

Factors are thin wrappers (``gtsam.CustomFactor``) around the batched numpy residuals of
:mod:`fhgraph.geometry.sampson` (GTSAM's ``CustomFactorExample.py`` pattern: a pure residual and
Jacobian function, measurements bound with ``functools.partial``, Jacobians filled only when GTSAM
asks). One factor holds all points of one residual group (the points on no plane, or the points of
one plane). A factor does not know how F or H_k are parameterized: it takes a model
(:mod:`fhgraph.graph.models`) whose ``F_lin`` / ``H_lin`` give the matrix and the transposed
Jacobian of its vec in the variables' tangent spaces, and its noise (a sigma, and per-point weights
or 2x2 whitening) from :mod:`fhgraph.graph.noise`. The factors of a pair's planes share one stacked
evaluation (:func:`homography_factors`); the residual terms are built by the model and may serve
several graphs. A factor with more than COMPRESS_MIN_ROWS residual rows hands GTSAM an equivalent
square system (the same cost and normal equations) instead of one row per point residual. All
residuals are in the common-scale normalized frame (:class:`fhgraph.geometry.frames.Frame`).
Links between pairs are in :mod:`fhgraph.graph.links`.
"""

from __future__ import annotations

from functools import partial

import gtsam
import numpy as np

from ..geometry.sampson import EpipolarTerm, HomographyTerm, HomographyTerms

__all__ = [
    "COMPRESS_MIN_ROWS",
    "epipolar_factor",
    "homography_factors",
    "homography_factor",
    "linear_gauge_factor",
    "reduced_gauge",
    "full_gauge",
    "free_homography_gauge",
    "epipole_prior_factor",
    "homography_prior_factor",
    "dehomogenize",
]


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


def _epipolar_error(model, term: EpipolarTerm, weights, compress, this, values, H):
    want = H is not None
    F, Dt = model.F_lin(values, want)
    if not want:
        r = term.residuals(F)
        r = r if weights is None else r * weights
        return _norm_only(r, sum(model.F_dims())) if compress else r
    r, J = term.linearize(F)  # J (9, N)
    if weights is not None:
        r = r * weights
        J = J * weights
    if compress:
        A = np.vstack([J, r])
        return _compressed(H, Dt, A @ A.T, model.F_dims())
    _assign(H, Dt, J, model.F_dims())
    return r


def _homography_error(model, k, term: HomographyTerm, weights, dims, compress, this, values, H):
    want = H is not None
    Hm, Dt = model.H_lin(values, k, want)
    if not want:  # r (2, N): residual rows ordered first components, then second
        return _homography_rows(term.residuals(Hm), None, None, weights, dims, compress, None)
    r, J = term.linearize(Hm)  # (2, 9, N)
    return _homography_rows(r, J, Dt, weights, dims, compress, H)


def _weighted(a: np.ndarray, weights) -> np.ndarray:
    """Per point i (the last axis of a: (2, N) rows or (2, 9, N) Jacobians), the point's two
    homography rows times weights[i] ((N,) scalars) or mixed by weights[i] ((N, 2, 2) matrices)."""
    if weights is None:
        return a
    if weights.ndim == 1:
        return a * weights
    Wt = weights.transpose(1, 2, 0)  # (2, 2, N); broadcasting is 10x faster than einsum on these sizes
    if a.ndim == 2:
        return (Wt * a[None]).sum(axis=1)
    return (Wt[:, :, None, :] * a[None]).sum(axis=1)


def _homography_rows(r, J, Dt, weights, dims, compress, H):
    """A homography factor's error rows from r (2, N) and, when GTSAM asks (H not None), its
    Jacobian blocks from J (2, 9, N) = d r / d vec(H) and Dt (dims, 9) = d vec(H) / d variables.
    ``weights``: None, (N,) per-point factors or (N, 2, 2) per-point whitening matrices."""
    if H is None:
        r = _weighted(r, weights).ravel()
        return _norm_only(r, sum(dims)) if compress else r
    if weights is not None:
        r = _weighted(r, weights)
        J = _weighted(J, weights)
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


def epipolar_factor(model, term: EpipolarTerm, sigma: float, weights=None):
    """Sampson epipolar residuals (14) of the N points of ``term`` (normalized frame), one factor,
    on the variables of ``model``'s F (``model.F_keys()``).

    ``weights`` (N,) multiplies each point's residual (square roots of IRLS weights); it is read at
    every evaluation, so it may be updated in place between solves. Above COMPRESS_MIN_ROWS points
    the factor's rows are an equivalent square system (:func:`_compressed`), not one per point.
    A term may serve several graphs (it only caches values keyed by F).
    """
    noise, compress = _noise(len(term), sum(model.F_dims()), sigma)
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

    def __init__(self, model, ks: list, term: HomographyTerms):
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
            Hs = self.model.A_of(M)[None] - e[None, :, None] * V[:, None, :]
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


def homography_factors(model, term: HomographyTerms, ks: list, sigmas: list, weights=None) -> list:
    """Sampson homography residuals (15), one factor per plane of ``term`` (its groups of points, in
    order), for the planes at positions ``ks`` of a joint model (shared e2 and R or A, its v_k),
    with noise ``sigmas[g]`` for the g-th. ``weights``: None or, per plane, None, (N_k,) square
    roots of IRLS weights or (N_k, 2, 2) whitening matrices. Each factor has 2 rows per point
    (above COMPRESS_MIN_ROWS rows an equivalent square system); the factors of one call share the
    evaluation of their residuals (:class:`_Planes`)."""
    if len(ks) != len(term.slices) or len(sigmas) != len(ks):
        raise ValueError(f"ks, sigmas: expected one plane position and sigma per plane of the term "
                         f"({len(term.slices)}), got {len(ks)} and {len(sigmas)}")
    weights = [None] * len(ks) if weights is None else list(weights)
    shared = _Planes(model, ks, term)
    out = []
    for g, (k, sl, w, sigma) in enumerate(zip(ks, term.slices, weights, sigmas)):
        dims = model.H_dims(k)
        noise, compress = _noise(2 * (sl.stop - sl.start), sum(dims), sigma)
        out.append(gtsam.CustomFactor(noise, model.H_keys(k), partial(_plane_error, shared, g, w, dims, compress)))
    return out


def homography_factor(model, k: int, term: HomographyTerm, sigma: float, weights=None):
    """Sampson residuals (15) of the points of ``term`` for the homography of the plane at
    position k of ``model`` (``model.H_lin``), one factor; ``weights`` as for
    :func:`homography_factors`."""
    dims = model.H_dims(k)
    noise, compress = _noise(2 * len(term), sum(dims), sigma)
    return gtsam.CustomFactor(noise, model.H_keys(k), partial(_homography_error, model, k, term,
                                                              weights, dims, compress))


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


def reduced_gauge(keys, R0: np.ndarray, v0: list[np.ndarray], sigma: float, direction=None):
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


def full_gauge(keys, e0: np.ndarray, A0: np.ndarray, sigma: float):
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


def dehomogenize(y: np.ndarray):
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
    p, J = dehomogenize(w[None])
    if H is not None:
        H[0] = J[0] @ iT2 @ u.basis()
    return p[0] - mean


def epipole_prior_factor(keys, T2: np.ndarray, mean: np.ndarray, cov: np.ndarray, homogeneous: bool):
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


def _homography_prior_error(model, k, T1, iT2, x, target, this, values, H):
    Hn, Dt = model.H_lin(values, k, H is not None)
    Hp = iT2 @ Hn @ T1
    X = np.column_stack([x, np.ones(len(x))])
    p, J = dehomogenize(X @ Hp.T)
    r = (p - target).ravel()
    if H is not None:
        # d y / d vec(Hp): J_i (2x3) times d(Hp x)/d vec(Hp) = kron(I3, x^T)
        dy = np.einsum("mab,mc->mabc", J, X).reshape(len(x) * 2, 9)
        dy = dy @ np.kron(iT2, T1.T)  # d vec(Hp) / d vec(Hn)
        i = 0
        for n, d in enumerate(model.H_dims(k)):
            H[n] = dy @ Dt[i:i + d].T
            i += d
    return r


def homography_prior_factor(model, k: int, T1, T2, corners: np.ndarray, H_prior: np.ndarray, sigma: float):
    """Prior on the homography of the plane at position k of ``model``: the transfers of ``corners``
    (M, 2) of view 1 by H lie within sigma pixels (isotropic, independent) of their transfers by
    ``H_prior`` (pixels); T1, T2 map pixels to the model's frame."""
    X = np.column_stack([corners, np.ones(len(corners))])
    y = X @ np.asarray(H_prior, dtype=float).T
    target = y[:, :2] / y[:, 2:3]
    noise = gtsam.noiseModel.Isotropic.Sigma(2 * len(corners), sigma)
    return gtsam.CustomFactor(noise, model.H_keys(k), partial(_homography_prior_error, model, k, T1, np.linalg.inv(T2),
                                                        np.asarray(corners, dtype=float), target))


