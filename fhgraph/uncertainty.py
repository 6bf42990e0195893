"""Covariance of F, H_k, e2 and transferred points from ``gtsam.Marginals``.

The graph of an estimate is rebuilt at the solution (data factors, priors and the gauge prior) and
``gtsam.Marginals`` gives the covariance of the variables in their tangent spaces, in this order:

* e: the epipole in view 2 (normalized frame), 2 coordinates in ``gtsam.Unit3(e).basis()``;
* R (6, reduced form, rows other than j, row-major) or A (9, full form, row-major);
* v_k (3 each) for the planes in increasing id order (joint), or h_k (9 each, free vec(H_k)) for
  the separate estimates.

The parameters have a gauge freedom (reduced: (R, v_k) -> (s R, s v_k); full: also A -> A + e eta^T,
vbar_k -> vbar_k + eta), fixed by one prior row per freedom (:mod:`fhgraph.factors`). Covariances of
what users see - F, H_k, e2 and transferred points - do not depend on that choice (tests show it);
those of the raw variables do. Everything is first order (the Cramer-Rao / KCR bound of the Sampson
model at the estimate), scaled by the result's sigma in pixels.
"""

from __future__ import annotations

import gtsam
import numpy as np

__all__ = ["parameter_covariance", "covariance_F", "covariance_H", "covariance_e2", "covariance_transfer",
           "marginals"]


def _variables(problem) -> list[tuple[str, int, int]]:
    """(name, key, tangent dim) of the problem's variables, in the documented order."""
    keys = problem.keys
    if problem.method == "homography":
        return [("h", keys.h(0), 9)]
    out = [("e", keys.e, 2)]
    full = problem.method == "joint" and problem.parameterization == "full"
    out.append(("A", keys.A, 9) if full else ("R", keys.R, 6))
    for k, pid in enumerate(problem.plane_ids):
        if problem.method == "joint":
            out.append((f"v[{pid}]", keys.v(k), 3))
        else:
            out.append((f"h[{pid}]", keys.h(k), 9))
    return out


def marginals(result, gauge_direction=None):
    """(gtsam.Marginals, {name: key}) of an estimate; names as in :func:`_variables`."""
    st = _require(result)
    problem = st["problem"]
    linked = st.get("linked")
    if linked is not None:  # a pair of a linked ViewGraph: marginals of the whole graph
        if gauge_direction is not None:
            raise ValueError("gauge_direction: not supported for pairs of a linked graph")
        return linked.marginals(), {name: key for name, key, _ in _variables(problem)}
    graph, values = problem.graph(gauge_direction), problem.values(st["params"])
    m = gtsam.Marginals(graph, values)
    problem.release()
    return m, {name: key for name, key, _ in _variables(problem)}


def parameter_covariance(result, gauge_direction=None) -> np.ndarray:
    """Joint covariance of all variables' tangent coordinates (documented order), normalized units."""
    m, _ = marginals(result, gauge_direction)
    var = _variables(result._state["problem"])
    kv = gtsam.KeyVector([k for _, k, _ in var])
    jm = m.jointMarginalCovariance(kv)
    return np.block([[jm.at(a, b) for _, b, _ in var] for _, a, _ in var]) * result._state["cov_scale"]


def _require(result):
    st = result._state
    if st is None:
        raise ValueError("covariance: method='linear' estimates carry no covariance; use 'joint' or 'separate'")
    return st


def _model_jacobians(result):
    """Normalized-frame F_n, [H_n] and d vec / d theta (full tangent vector) of each."""
    st = _require(result)
    problem = st["problem"]
    values = problem.values(st["params"])
    var = _variables(problem)
    offs, o = {}, 0
    for _, key, d in var:
        offs[key] = (o, d)
        o += d
    def place(keys, blocks):
        J = np.zeros((9, o))
        for key, B in zip(keys, blocks):
            a, d = offs[key]
            J[:, a:a + d] = B
        return J

    if problem.method == "homography":
        key = problem.keys.h(0)
        return None, [(values.atVector(key).reshape(3, 3), place([key], [np.eye(9)]))]
    model = problem.model()
    F, dF = model.F(values, True)
    out_F = (F, place(model.F_keys(), dF))
    out_H = []
    for k in range(len(problem.plane_ids)):
        if problem.method == "joint":
            H, dH = model.H(values, k, True)
            out_H.append((H, place(model.H_keys(k), dH)))
        else:
            key = problem.keys.h(k)
            out_H.append((values.atVector(key).reshape(3, 3), place([key], [np.eye(9)])))
    return out_F, out_H


def _normalized_jacobian(M: np.ndarray, dM: np.ndarray) -> np.ndarray:
    """Jacobian of normalize_matrix(M) (unit norm, sign fixed) given d vec(M)."""
    m = M.ravel()
    n = np.linalg.norm(m)
    u = m / n
    sgn = 1.0 if u[np.argmax(np.abs(u))] > 0 else -1.0
    return sgn * ((np.eye(9) - np.outer(u, u)) / n) @ dM


def _pixel_F_jac(result):
    st = result._state
    (Fn, dFn), _ = _model_jacobians(result)
    T1, T2 = st["T1"], st["T2"]
    K = np.kron(T2.T, T1.T)  # vec(T2^T F T1) = kron(T2^T, T1^T) vec(F)
    Fp = T2.T @ Fn @ T1
    return _normalized_jacobian(Fp, K @ dFn)


def _pixel_H_jac(result, plane):
    st = result._state
    problem = st["problem"]
    if plane not in problem.plane_ids:
        raise ValueError(f"plane: expected one of the estimated planes {problem.plane_ids}, got {plane!r}")
    _, Hs = _model_jacobians(result)
    Hn, dHn = Hs[problem.plane_ids.index(plane)]
    T1, iT2 = st["T1"], np.linalg.inv(st["T2"])
    K = np.kron(iT2, T1.T)
    return iT2 @ Hn @ T1, _normalized_jacobian(iT2 @ Hn @ T1, K @ dHn)


def covariance_F(result, gauge_direction=None) -> np.ndarray:
    """(9, 9) covariance of vec(F) (row-major) of ``result.F`` (unit norm, sign fixed); rank 7."""
    J = _pixel_F_jac(result)
    C = J @ parameter_covariance(result, gauge_direction) @ J.T
    return 0.5 * (C + C.T)


def covariance_H(result, plane, gauge_direction=None) -> np.ndarray:
    """(9, 9) covariance of vec(H_k) (row-major) of ``result.H[plane]``; rank 8."""
    _, J = _pixel_H_jac(result, plane)
    C = J @ parameter_covariance(result, gauge_direction) @ J.T
    return 0.5 * (C + C.T)


def _e2_jacobians(result):
    st = result._state
    iT2 = np.linalg.inv(st["T2"])
    u = gtsam.Unit3(st["params"]["e"])
    w = iT2 @ u.point3()
    o = sum(d for *_, d in _variables(st["problem"]))
    dw = np.zeros((3, o))
    dw[:, :2] = iT2 @ u.basis()
    return w, dw


def covariance_e2(result, homogeneous: bool = False, gauge_direction=None) -> np.ndarray:
    """(2, 2) covariance of the epipole in view 2.

    Default: of its pixel position, pixels squared. If the epipole is at infinity or farther than
    1e6 px from the centroid of the points of view 2 this raises ValueError; then use
    ``homogeneous=True``: the covariance in the tangent space of the unit sphere at ``result.e2``,
    in the basis ``gtsam.Unit3(result.e2).basis()``.
    """
    st = _require(result)
    w, dw = _e2_jacobians(result)
    P = parameter_covariance(result, gauge_direction)
    if homogeneous:
        n = np.linalg.norm(w)
        q = w / n
        sgn = 1.0 if q @ result.e2 >= 0 else -1.0
        B = gtsam.Unit3(result.e2).basis()
        J = sgn * B.T @ ((np.eye(3) - np.outer(q, q)) / n) @ dw
    else:
        iT2 = np.linalg.inv(st["T2"])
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


def covariance_transfer(result, plane, x, gauge_direction=None) -> np.ndarray:
    """(M, 2, 2) covariance, pixels squared, of the points H_k x for (M, 2) pixel points x of view 1."""
    from ._checks import check_points

    x = check_points(x, "x")
    Hp, J = _pixel_H_jac(result, plane)
    X = np.column_stack([x, np.ones(len(x))])
    y = X @ Hp.T
    w = y[:, 2]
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
    P = parameter_covariance(result, gauge_direction)
    C = np.einsum("mat,ts,mbs->mab", G, P, G)
    return 0.5 * (C + np.swapaxes(C, 1, 2))
