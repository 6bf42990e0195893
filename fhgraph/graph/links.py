"""Factors that link view pairs of a :class:`fhgraph.ViewGraph`: homography composition, epipolar transfer and
(calibrated pairs) relative-pose composition.

Each link sees a pair's model through a :class:`PixelModel` (its F and H_k in pixels with Jacobians
in that pair's variables), so it works with any two-view model of :mod:`fhgraph.graph.models`.
"""

from __future__ import annotations

from functools import partial

import gtsam
import numpy as np

from ..geometry import parameterization as par
from .factors import dehomogenize

__all__ = ["PixelModel", "homography_composition_factor", "epipolar_transfer_factor", "pose_composition_factor",
           "transfer_whitening"]


class PixelModel:
    """A pair's F and H_k in pixels, with Jacobians with respect to that pair's variables."""

    def __init__(self, model, T1: np.ndarray, T2: np.ndarray):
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
    yd, Jd = dehomogenize(X @ Hik.T)  # directly to view k
    yc, Jc = dehomogenize(Y @ Hjk.T)  # through view j: H_jk H_ij x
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
        return list(zip(pm.model.H_keys(k), pm.model.H_dims(k)))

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
    p, Jp = dehomogenize((S1 @ l2[:, :, None])[:, :, 0])  # l1 x l2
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
    p, Jp = dehomogenize((S1 @ l2[:, :, None])[:, :, 0])  # l1 x l2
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
    dims = tuple(list(zip(pm.model.F_keys(), pm.model.F_dims())) for pm in (pm_ik, pm_jk))
    Xi = np.column_stack([np.asarray(xi, float), np.ones(len(xi))])
    Xj = np.column_stack([np.asarray(xj, float), np.ones(len(xj))])
    noise = gtsam.noiseModel.Isotropic.Sigma(2 * len(xi), sigma)
    return gtsam.CustomFactor(noise, slots, partial(_transfer_error, pm_ik, pm_jk, Xi, Xj, np.asarray(xk, float),
                                                    np.asarray(W, float), slots, dims))


def _pose_residual(R_ij, R_jk, R_ik, t_ij, t_jk, t_ik) -> np.ndarray:
    """(4,): Log(R_ik^T R_jk R_ij) (radians) and t_ik . ((R_jk t_ij) x t_jk) (the sine of t_ik's angle
    out of the plane of the composed translations) for rotation matrices R and unit vectors t."""
    w = gtsam.Rot3.Logmap(gtsam.Rot3(R_ik.T @ R_jk @ R_ij))
    return np.append(w, t_ik @ np.cross(R_jk @ t_ij, t_jk))


def _pose_error(keys, step, this, values, H):
    R = [values.atRot3(k) for k in keys[:3]]
    t = [values.atUnit3(k) for k in keys[3:]]

    def residual(Rs, ts):
        return _pose_residual(*[r.matrix() for r in Rs], *[u.point3() for u in ts])

    r = residual(R, t)
    if H is not None:  # central differences in each variable's tangent space (Rot3: 3, Unit3: 2)
        for n in range(6):
            d = 3 if n < 3 else 2
            J = np.zeros((4, d))
            for a in range(d):
                delta = np.zeros(d)
                delta[a] = step
                plus, minus = list(R + t), list(R + t)
                plus[n], minus[n] = plus[n].retract(delta), minus[n].retract(-delta)
                J[:, a] = (residual(plus[:3], plus[3:]) - residual(minus[:3], minus[3:])) / (2 * step)
            H[n] = J
    return r


def pose_composition_factor(R_keys: tuple, t_keys: tuple, sigma_R: float, sigma_t: float):
    """Link the calibrated relative poses of views i < j < k (X_j = R_ij X_i + t_ij, |t| = 1):
    R_ik = R_jk R_ij (residual Log(R_ik^T R_jk R_ij), radians, noise sigma_R) and t_ik in the plane
    of R_jk t_ij and t_jk, where the composed translation lies for any scales (their signs are not
    tested; residual t_ik . ((R_jk t_ij) x t_jk), noise sigma_t). R_keys, t_keys: the (ij, jk, ik)
    pairs' Rot3 and Unit3 keys. A constraint between the pairs' models, not a new measurement."""
    keys = list(R_keys) + list(t_keys)
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([sigma_R] * 3 + [sigma_t], dtype=float))
    return gtsam.CustomFactor(noise, keys, partial(_pose_error, keys, 1e-6))
