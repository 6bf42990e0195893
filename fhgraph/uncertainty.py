"""Covariance queries: F, H_k, e2 and transferred points from ``gtsam.Marginals``.

An estimate's :class:`Solution` (its problem and parameters) rebuilds the graph at the solution (data factors, priors and the gauge prior) and
``gtsam.Marginals`` gives the covariance of the variables in their tangent spaces, in this order:

* e: the epipole in view 2 (normalized frame), 2 coordinates in ``gtsam.Unit3(e).basis()``;
* R (6, reduced form, rows other than j, row-major) or A (9, full form, row-major);
* v_k (3 each) for the planes in increasing id order (joint), or h_k (9 each, free vec(H_k)) for
  the separate estimates.

Calibrated estimates (K1, K2 given; :class:`fhgraph.graph.models.Calibrated`) have instead R (3:
the rotation vector w, radians, R Exp(w)), t (2: ``gtsam.Unit3(t).basis()``) and n_k (3 each),
with no gauge freedom, so their covariances are those of the parameters themselves
(:meth:`Solution.covariance_pose`, :meth:`Solution.covariance_normal`).

The parameters have a gauge freedom (reduced: (R, v_k) -> (s R, s v_k); full: also A -> A + e eta^T,
vbar_k -> vbar_k + eta), fixed by one prior row per freedom (the model's ``gauge_factors``, :mod:`fhgraph.graph.models`). Covariances of
what users see - F, H_k, e2 and transferred points - do not depend on that choice (tests show it);
those of the raw variables do. Everything is first order (the Cramer-Rao / KCR bound of the Sampson
model at the estimate), scaled by the result's sigma in pixels.

Planes called flat under ``relief="estimate"``. A plane whose relief test did not call it rough is
fitted with the paper's model (tau_k = 0), but its along components may still carry relief below the
test's reach (at tau = sigma and 20 points, 60-75% of simulated rough planes are called flat). The
covariance then adds what that does to the estimate (the sandwich form for a misweighted fit):
with P the covariance above, A_i the whitened Jacobian rows of plane point i and dS_i the covariance
of its whitened residual rows beyond the model's, Cov = P + P (sum_i A_i^T dS_i A_i) P, where
dS_i = t_k^2 / sigma_k^2 (M_i u_i)(M_i u_i)^T, u_i the point's relief direction, M_i its weights, and
t_k^2 the plane's along variance beyond its noise (``ReliefEstimate.excess2``: shrunk across the
pair's planes like tau_k, 0 when below the noise). A plane fitted with relief and every
``relief=0.0`` estimate are unchanged.
"""

from __future__ import annotations

import gtsam
import numpy as np

from ._checks import check_labels, check_pair, check_points
from .errors import DegenerateError
from .geometry import epipolar_residuals, homography_residuals
from .geometry.relief import relief_directions

__all__ = ["Solution", "parameter_covariance", "covariance_F", "covariance_H", "covariance_e2",
           "covariance_transfer", "marginals", "deletion_statistics"]


def _singular(exc: RuntimeError) -> DegenerateError:
    return DegenerateError(f"covariance: the estimate's information matrix is singular, so it has no covariance "
                           f"(some parameter is not determined by the data: too few points with non-zero weight "
                           f"on a plane or off all planes?); GTSAM said: {exc}")


def _normalized_jacobian(M: np.ndarray, dM: np.ndarray) -> np.ndarray:
    """Jacobian of normalize_matrix(M) (unit norm, sign fixed) given d vec(M)."""
    m = M.ravel()
    n = np.linalg.norm(m)
    u = m / n
    sgn = 1.0 if u[np.argmax(np.abs(u))] > 0 else -1.0
    return sgn * ((np.eye(9) - np.outer(u, u)) / n) @ dM


class Solution:
    """The solution of an estimate: its :class:`fhgraph.graph.problem.PairProblem`, the parameters
    at the estimate and, for a pair of a linked ViewGraph, the whole linked graph. It answers the
    covariance queries of a result; ``gtsam.Marginals`` is built at the first query and kept (it is
    not pickled: results travel through process pools)."""

    def __init__(self, problem, params: dict, linked=None, unmodelled=None):
        self.problem = problem
        self.params = params
        self.linked = linked
        # plane position -> along variance of the plane beyond the model's (normalized frame; see the module doc)
        self.unmodelled = {k: float(v) for k, v in (unmodelled or {}).items() if v > 0}
        self._marginals = None

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_marginals"] = None
        return state

    def variables(self) -> list[tuple[str, int, int]]:
        """(name, key, tangent dim) of the variables, in the documented order."""
        return self.problem.model.variables(self.problem.plane_ids)

    def marginals(self, gauge_direction=None):
        """(gtsam.Marginals, {name: key}) at the estimate; names "e", "R" or "A", "v[k]" or "h[k]"."""
        names = {name: key for name, key, _ in self.variables()}
        if self.linked is not None:  # a pair of a linked ViewGraph: marginals of the whole graph
            if gauge_direction is not None:
                raise ValueError("gauge_direction: not supported for pairs of a linked graph")
            return self.linked.marginals(), names
        if gauge_direction is None and self._marginals is not None:
            return self._marginals, names
        problem = self.problem
        try:
            m = gtsam.Marginals(problem.graph(gauge_direction), problem.values(self.params))
        except RuntimeError as exc:
            raise _singular(exc) from None
        finally:
            problem.data.release()
        if gauge_direction is None:
            self._marginals = m
        return m, names

    def parameter_covariance(self, gauge_direction=None) -> np.ndarray:
        """Joint covariance of all variables' tangent coordinates (documented order), normalized units."""
        m, _ = self.marginals(gauge_direction)
        var = self.variables()
        try:  # GTSAM can find the system indeterminate only here (nearly singular, seen under Tukey)
            jm = m.jointMarginalCovariance(gtsam.KeyVector([k for _, k, _ in var]))
        except RuntimeError as exc:
            raise _singular(exc) from None
        P = np.block([[jm.at(a, b) for _, b, _ in var] for _, a, _ in var])
        if self.unmodelled and self.linked is None:
            P = P + P @ self._unmodelled_information() @ P
            P = 0.5 * (P + P.T)
        return P

    def _unmodelled_information(self) -> np.ndarray:
        """sum_i A_i^T dS_i A_i over the points of the planes in ``unmodelled`` (module docstring),
        in the documented variable order."""
        from .geometry.relief import plane_relief_parts
        from .geometry.sampson import HomographyTerm

        problem = self.problem
        out_F, out_H = self._model_jacobians()
        masks = problem.data.masks()[1]
        B = 0.0
        for k, t2 in self.unmodelled.items():
            Hn, dH = out_H[k]
            x1, x2 = problem.data.x1[masks[k]], problem.data.x2[masks[k]]
            _, J = HomographyTerm(x1, x2, precompute=False).linearize(Hn)  # (2, 9, N): d r / d vec(H)
            _, u = plane_relief_parts(out_F[0], np.broadcast_to(Hn, (len(x1), 3, 3)), x1, x2)
            M = problem.noise.point_matrices(k, len(x1))
            if M is None:
                g = u
            elif M.ndim == 1:
                g = u * (M * M)[:, None]
            else:
                g = np.einsum("iba,ibc,ic->ia", M, M, u)  # M_i^T M_i u_i
            c = np.einsum("ai,aki->ik", g.T, J) @ dH  # (N, p): J_i^T M_i^T M_i u_i, in the variables
            sigma = problem.noise.sigma_of(k)
            B = B + (t2 / sigma**4) * (c.T @ c)
        return B

    def _model_jacobians(self):
        """Normalized-frame (F_n, d vec / d theta) or None, and [(H_n, d vec / d theta)] of each plane."""
        model = self.problem.model
        values = model.values(self.params)
        offs, o = {}, 0
        for _, key, d in self.variables():
            offs[key] = (o, d)
            o += d

        def place(M, Dt, keys):
            J = np.zeros((9, o))
            i = 0
            for key in keys:
                a, d = offs[key]
                J[:, a:a + d] = Dt[i:i + d].T
                i += d
            return M, J

        out_F = None
        if model.has_F:
            out_F = place(*model.F_lin(values, True), model.F_keys())
        out_H = [place(*model.H_lin(values, k, True), model.H_keys(k)) for k in range(len(self.problem.plane_ids))]
        return out_F, out_H

    def _require_F(self, query: str):
        if not self.problem.model.has_F:
            raise ValueError(f"{query}: this estimate has no F (a pure rotation, Status.ROTATION_ONLY, or a "
                             "homography alone), so it has no F or epipole covariance")

    def _pixel_F_jac(self):
        self._require_F("covariance_F")
        fr = self.problem.frame
        (Fn, dFn), _ = self._model_jacobians()
        K = np.kron(fr.T2.T, fr.T1.T)  # vec(T2^T F T1) = kron(T2^T, T1^T) vec(F)
        return _normalized_jacobian(fr.T2.T @ Fn @ fr.T1, K @ dFn)

    def _pixel_H_jac(self, plane):
        ids = self.problem.plane_ids
        if not ids:
            raise ValueError("plane: this estimate carries no homography covariance (its homographies, if any, were "
                             "fitted one by one: method='separate' with K refines E alone); "
                             "fhgraph.estimate_homography on a plane's points gives one")
        if plane not in ids:
            raise ValueError(f"plane: expected one of the estimated planes {ids}, got {plane!r}")
        _, Hs = self._model_jacobians()
        Hn, dHn = Hs[ids.index(plane)]
        fr = self.problem.frame
        T1, iT2 = fr.T1, np.linalg.inv(fr.T2)
        K = np.kron(iT2, T1.T)
        return iT2 @ Hn @ T1, _normalized_jacobian(iT2 @ Hn @ T1, K @ dHn)

    def covariance_F(self, gauge_direction=None) -> np.ndarray:
        """(9, 9) covariance of vec(F) (row-major) of the result's F (unit norm, sign fixed); rank 7."""
        J = self._pixel_F_jac()
        C = J @ self.parameter_covariance(gauge_direction) @ J.T
        return 0.5 * (C + C.T)

    def covariance_H(self, plane, gauge_direction=None) -> np.ndarray:
        """(9, 9) covariance of vec(H_k) (row-major) of the result's H[plane]; rank 8."""
        _, J = self._pixel_H_jac(plane)
        C = J @ self.parameter_covariance(gauge_direction) @ J.T
        return 0.5 * (C + C.T)

    def covariance_pose(self) -> np.ndarray:
        """(5, 5) covariance of a calibrated estimate's (w, t): the rotation vector (radians) then t in
        ``gtsam.Unit3(t).basis()``; (3, 3) for a rotation-only estimate."""
        var = self.variables()
        if not var or var[0][0] != "R" or not getattr(self.problem.model, "calibrated", False):
            raise ValueError("covariance_pose: not a calibrated estimate")
        d = sum(dim for name, _, dim in var if name in ("R", "t"))
        return self.parameter_covariance()[:d, :d]

    def covariance_normal(self, plane) -> np.ndarray:
        """(3, 3) covariance of a calibrated estimate's n_k for the plane id ``plane``."""
        if not getattr(self.problem.model, "calibrated", False):
            raise ValueError("covariance_normal: not a calibrated estimate")
        ids = self.problem.plane_ids
        names = [name for name, _, _ in self.variables()]
        if plane not in ids or f"n[{plane}]" not in names:
            raise ValueError(f"plane: expected one of the estimated planes {ids}, got {plane!r}")
        o = 5 + 3 * ids.index(plane)
        return self.parameter_covariance()[o:o + 3, o:o + 3]

    def covariance_e2(self, homogeneous: bool = False, gauge_direction=None) -> np.ndarray:
        """(2, 2) covariance of the epipole in view 2 (see :func:`covariance_e2`)."""
        self._require_F("covariance_e2")
        iT2 = np.linalg.inv(self.problem.frame.T2)
        model = self.problem.model
        if hasattr(model, "epipole_lin"):  # the epipole is a function of the variables (calibrated: K2 t)
            en, D = model.epipole_lin(self.params)
            w, dw = iT2 @ en, iT2 @ D
        else:
            u = gtsam.Unit3(self.params["e"])
            w = iT2 @ u.point3()
            dw = np.zeros((3, sum(d for *_, d in self.variables())))
            dw[:, :2] = iT2 @ u.basis()
        e2 = self.problem.frame.e2_to_pixels(model.epipole(self.params))
        P = self.parameter_covariance(gauge_direction)
        if homogeneous:
            n = np.linalg.norm(w)
            q = w / n
            sgn = 1.0 if q @ e2 >= 0 else -1.0
            B = gtsam.Unit3(e2).basis()
            J = sgn * B.T @ ((np.eye(3) - np.outer(q, q)) / n) @ dw
        else:
            centre = iT2[:2, 2]  # the normalized frame's origin is the centroid of view 2's points
            if abs(w[2]) < 1e-12 * np.linalg.norm(w) or np.linalg.norm(w[:2] / w[2] - centre) > 1e6:
                raise ValueError("covariance_e2: the epipole is at infinity or farther than 1e6 px from the points "
                                 "of view 2; its pixel covariance is not meaningful. Use "
                                 "covariance_e2(homogeneous=True) for the covariance on the unit sphere")
            p = w[:2] / w[2]
            Jd = np.array([[1 / w[2], 0, -p[0] / w[2]], [0, 1 / w[2], -p[1] / w[2]]])
            J = Jd @ dw
        C = J @ P @ J.T
        return 0.5 * (C + C.T)

    def covariance_transfer(self, plane, x, gauge_direction=None) -> np.ndarray:
        """(M, 2, 2) covariance, pixels squared, of the points H_k x for (M, 2) pixel points x of view 1."""
        x = check_points(x, "x")
        Hp, J = self._pixel_H_jac(plane)
        X = np.column_stack([x, np.ones(len(x))])
        y = X @ Hp.T
        w = y[:, 2]
        far = np.abs(w) <= 1e-12 * np.linalg.norm(y, axis=1)
        if far.any():
            raise ValueError(f"x: rows {np.flatnonzero(far)[:10].tolist()} are mapped to infinity by H[{plane}] "
                             "(on its vanishing line), so their transfers have no pixel covariance")
        p = y[:, :2] / w[:, None]
        D = np.zeros((len(x), 2, 3))
        D[:, 0, 0] = D[:, 1, 1] = 1 / w
        D[:, :, 2] = -p / w[:, None]
        dy = np.einsum("mab,mc->mabc", D, X).reshape(len(x), 2, 9)  # d p / d vec(Hp)
        # Hp and the normalized H differ by a scale; p is scale-free, so chain through the normalized one
        Hn = Hp / np.linalg.norm(Hp)
        sgn = 1.0 if Hn.ravel()[np.argmax(np.abs(Hn))] > 0 else -1.0
        dy = dy * (np.linalg.norm(Hp) * sgn)
        G = np.einsum("mak,kt->mat", dy, J)
        P = self.parameter_covariance(gauge_direction)
        C = np.einsum("mat,ts,mbs->mab", G, P, G)
        return 0.5 * (C + np.swapaxes(C, 1, 2))


# -- the same queries on a result (tests and advanced use: the gauge direction can be chosen) -------

def _solution(result) -> Solution:
    return result._solution()


def marginals(result, gauge_direction=None):
    """(gtsam.Marginals, {name: key}) of an estimate; names as in :meth:`Solution.variables`."""
    return _solution(result).marginals(gauge_direction)


def parameter_covariance(result, gauge_direction=None) -> np.ndarray:
    """Joint covariance of all variables' tangent coordinates (documented order), normalized units."""
    return _solution(result).parameter_covariance(gauge_direction)


def covariance_F(result, gauge_direction=None) -> np.ndarray:
    """(9, 9) covariance of vec(F) (row-major) of ``result.F`` (unit norm, sign fixed); rank 7."""
    return _solution(result).covariance_F(gauge_direction)


def covariance_H(result, plane, gauge_direction=None) -> np.ndarray:
    """(9, 9) covariance of vec(H_k) (row-major) of ``result.H[plane]``; rank 8."""
    return _solution(result).covariance_H(plane, gauge_direction)


def covariance_e2(result, homogeneous: bool = False, gauge_direction=None) -> np.ndarray:
    """(2, 2) covariance of the epipole in view 2.

    Default: of its pixel position, pixels squared. If the epipole is at infinity or farther than
    1e6 px from the centroid of the points of view 2 this raises ValueError; then use
    ``homogeneous=True``: the covariance in the tangent space of the unit sphere at ``result.e2``,
    in the basis ``gtsam.Unit3(result.e2).basis()``.
    """
    return _solution(result).covariance_e2(homogeneous, gauge_direction)


def covariance_transfer(result, plane, x, gauge_direction=None) -> np.ndarray:
    """(M, 2, 2) covariance, pixels squared, of the points H_k x for (M, 2) pixel points x of view 1."""
    return _solution(result).covariance_transfer(plane, x, gauge_direction)


def deletion_statistics(result, x1, x2, labels, robust=None, *, return_leverage: bool = False) -> tuple:
    """Leave-one-out test statistics of the points an estimate was fitted to: for each point, its
    residual under the estimate refitted without it, standardized by that residual's covariance
    (first order, the estimate's own covariance); chi-square with ``dof`` degrees of freedom (1 for a
    point on no plane, 2 on a plane) when the point belongs to the model.

    Why. A wrong match where the points constrain F or H_k weakly (beyond the others, near the edge
    of the image) pulls the estimate onto itself: its residual at the estimate is small, and the
    usual test against the chi-square bound passes it. Its residual under the estimate fitted
    without it is not. With C_i the covariance of point i's residual rows (sigma^2, or sigma^2 I +
    tau_k^2 u u^T on a plane with relief), M_i = J_i P J_i^T the covariance of the fitted residual
    (J_i the rows' Jacobian in vec(F) or vec(H_k), P the estimate's covariance of it) and w_i its
    IRLS weight under ``robust`` (1 without one), removing the point changes the fit by a rank-one
    (rank-two) update (Sherman-Morrison): its residual becomes r_(i) = (C_i / w_i) (C_i / w_i -
    M_i)^-1 r_i, of covariance V_i = C_i + M_i + M_i (C_i / w_i - M_i)^-1 M_i, and the statistic is
    r_(i)^T V_i^-1 r_(i) (for w_i = 1 and one row: r_i^2 / (C_i (1 - h_i)), h_i = M_i / C_i the
    point's leverage, the externally studentized residual of regression diagnostics).

    The same update gives each point's influence, its Cook's distance: the move of the estimate's
    parameters that removing it makes, in the metric of their covariance, r_i^T (C_i / w_i - M_i)^-1
    M_i (C_i / w_i - M_i)^-1 r_i (1: a move of one standard deviation).

    ``return_leverage``: also return each point's leverage, the largest eigenvalue of (C_i / w_i)^-1
    M_i (h_i above; in [0, 1)): the share of the estimate's information along some direction that
    the point holds alone. The fit moves a residual by h_i of its leave-one-out value (r_i = (1 - h_i)
    r_(i) for one row), so a point with h_i near 1 is all but unchecked by the others: its test
    statistic above cannot see even a large error.

    ``x1``, ``x2``: (N, 2) pixel points the estimate was fitted to; ``labels``: their (N,) plane ids
    as fitted (-1: on no plane); ``robust``: the estimate's :class:`fhgraph.robust.RobustLoss` or
    None. Returns (statistic (N,), dof (N,), Cook's distance (N,)), and leverage (N,) with
    ``return_leverage``. Needs an estimate with F (raises ValueError otherwise).
    """
    x1, x2 = check_pair(x1, x2)
    labels = check_labels(labels, len(x1))
    if result.F is None:
        raise ValueError("result: this estimate has no F (a pure rotation or a homography alone); the "
                         "leave-one-out test needs one")
    unknown = sorted(set(np.unique(labels[labels >= 0]).tolist()) - set(result.H))
    if unknown:
        raise ValueError(f"labels: plane ids {unknown[:5]} are not among the estimate's planes {sorted(result.H)}")
    if np.any(labels == -2):
        raise ValueError("labels: -2 (an outlier) marks a match the estimate was not fitted to; pass only "
                         "the matches it was fitted to")
    n = len(labels)
    stat, dof, cook, lev = np.zeros(n), np.ones(n, dtype=int), np.zeros(n), np.zeros(n)
    s2 = float(result.sigma) ** 2

    def weights(d):
        return robust.weight(d) if robust is not None else np.ones(len(d))

    off = labels < 0
    if off.any():
        r, J = epipolar_residuals(result.F, x1[off], x2[off], jacobian=True)
        M = np.einsum("ni,ij,nj->n", J, result.covariance_F(), J)
        Cw = s2 / np.maximum(weights(np.abs(r)), 1e-12)
        D = np.maximum(Cw - M, 1e-12 * s2)
        stat[off] = (Cw / D * r) ** 2 / (s2 + M + M * M / D)
        cook[off] = r * r * M / (D * D)
        lev[off] = M / Cw
    for k, H in result.H.items():
        on = labels == k
        if not on.any():
            continue
        r, J = homography_residuals(H, x1[on], x2[on], jacobian=True)  # (m, 2), (m, 2, 9)
        M = np.einsum("nai,ij,nbj->nab", J, result.covariance_H(k), J)
        C = np.broadcast_to(s2 * np.eye(2), M.shape).copy()
        tau = float(result.relief.get(k, 0.0))
        if tau > 0:
            u = relief_directions(result.F, H, x1[on], x2[on])
            C += tau * tau * u[:, :, None] * u[:, None, :]
        Cw = C / np.maximum(weights(np.linalg.norm(r, axis=1)), 1e-12)[:, None, None]
        Di = np.linalg.inv(Cw - M)
        rl = np.einsum("nab,nbc,nc->na", Cw, Di, r)
        V = C + M + M @ Di @ M
        stat[on] = np.einsum("na,na->n", rl, np.linalg.solve(V, rl[:, :, None])[:, :, 0])
        q = np.einsum("nab,nb->na", Di, r)
        cook[on] = np.einsum("na,nab,nb->n", q, M, q)
        dof[on] = 2
        if return_leverage:  # the largest generalized eigenvalue of (M, Cw): of Cw^-1/2 M Cw^-1/2
            Lc = np.linalg.cholesky(Cw)
            A = np.linalg.solve(Lc, np.linalg.solve(Lc, M).transpose(0, 2, 1))
            lev[on] = np.linalg.eigvalsh(0.5 * (A + A.transpose(0, 2, 1)))[:, -1]
    return (stat, dof, cook, lev) if return_leverage else (stat, dof, cook)
