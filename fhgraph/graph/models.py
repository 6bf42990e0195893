"""The two-view models, one class each: their variables, values, F and H_k, tangent layout and gauge.

A model owns everything that depends on how F and the H_k are parameterized:

* its GTSAM variables (keys from :class:`~fhgraph.graph.keys.Keys`) and the conversion between a
  parameter set (a dict of numpy arrays, normalized frame) and ``gtsam.Values``;
* F and H_k from values, with the transposed Jacobians of their vec (row-major) in the variables'
  tangent spaces (``F_lin``, ``H_lin``), which data factors, priors, links and covariance queries use;
* which residual terms it needs and which data factors it builds from them (with the noise of
  :mod:`fhgraph.graph.noise`), and the gauge prior that fixes its free directions;
* the variables' order and tangent dimensions for covariance queries (``variables``);
* how it is initialized from linear F and H estimates (Algorithm 1) and its a posteriori sigma.

Models (parameter sets in the normalized frame):

* :class:`JointReduced` (the paper's SIMU, eqs. 7, 9): ``e`` (3,) unit e2, ``R`` (6,), ``v`` list of
  (3,); F = [e]_x A_F, H_k = A_F - e v_k^T, A_F the rows of R with row j zero (footnote 3).
* :class:`JointFull` (eqs. 3, 4): ``e``, ``A`` (9,), ``v`` list of (3,) (vbar_k); F = [e]_x A,
  H_k = A - e vbar_k^T.
* :class:`Separate` (the paper's LM): ``e``, ``R`` of an F alone (reduced form, no plane), ``h`` list
  of (9,) free H_k, each refined on its own points.
* :class:`SingleHomography`: ``h`` [(9,)] - one free homography, no F.
* :class:`Calibrated` (known K1, K2): ``R`` (3, 3) rotation, ``t`` (3,) unit translation, ``n`` list of
  (3,) plane normals over distance; F = K2^-T [t]_x R K1^-1, H_k = K2 (R + t n_k^T) K1^-1 (K in the
  normalized frame, T K). :class:`RotationOnly`: ``R`` alone, every point on H = K2 R K1^-1.

A new model (calibrated cameras, say) is one new class here with the same methods; nothing else
switches on the model's kind.
"""

from __future__ import annotations

import gtsam
import numpy as np

from ..geometry import essential as ess
from ..geometry import parameterization as par
from ..geometry.sampson import EpipolarTerm, HomographyTerm, HomographyTerms, plane_groups
from . import factors as fac
from .keys import Keys
from .noise import ResidualNoise

__all__ = ["PairModel", "JointModel", "JointReduced", "JointFull", "Separate", "SingleHomography", "Calibrated",
           "RotationOnly", "model_class"]

# skew(E_i) for the unit vectors E_i: [b]_x M = sum_i b_i (_GEN[i] @ M)
_GEN = np.array([par.skew(np.eye(3)[i]) for i in range(3)])
_GEN.flags.writeable = False
_EYE3 = np.eye(3)
_EYE9T = np.eye(9)
_EYE9T.flags.writeable = False


def _unit(M: np.ndarray) -> np.ndarray:
    return M / np.linalg.norm(M)


class PairModel:
    """The interface every two-view model implements (see the module docstring).

    Class attributes: ``method`` (the name results report: "joint", "separate", "homography"),
    ``parameterization`` ("reduced" or "full"), ``independent`` (F and each H_k are estimated from
    their own points alone, so each must be determined on its own), ``has_F``.
    """

    method = ""
    parameterization = "reduced"
    independent = False
    has_F = True

    def __init__(self, keys: Keys, n_planes: int, j: int = 2):
        self.keys = keys
        self.n_planes = int(n_planes)
        self.j = int(j)

    def with_keys(self, keys: Keys) -> PairModel:
        """The same model on other keys (a pair of a linked graph)."""
        return type(self)(keys, self.n_planes, self.j)

    def restart(self, Fn: np.ndarray, Hn: list):
        """(model, parameter set) re-derived from the current F_n and H_k for a restarted solve, or
        None when a restart cannot help (the parameterization has no chart to change)."""
        return type(self).initialize(self.keys, Fn, Hn)

    # -- parameters <-> values ---------------------------------------------------------------
    @classmethod
    def initialize(cls, keys: Keys, Fn: np.ndarray | None, Hn: list) -> tuple[PairModel, dict]:
        """(model, parameter set) from F and H_k in the normalized frame (Algorithm 1 where it applies)."""
        raise NotImplementedError

    def values(self, params: dict) -> gtsam.Values:
        raise NotImplementedError

    def read(self, values: gtsam.Values) -> dict:
        raise NotImplementedError

    def FH(self, params: dict):
        """(F or None, [H_k]) in the normalized frame for a parameter set."""
        raise NotImplementedError

    def epipole(self, params: dict) -> np.ndarray | None:
        """e2 in the normalized frame (3,), F^T e2 = 0 exactly, or None without F."""
        return np.asarray(params["e"]) if "e" in params else None

    # -- tangent layout ------------------------------------------------------------------------
    def variables(self, plane_ids: list) -> list[tuple[str, int, int]]:
        """(name, key, tangent dim) of the variables, in the order covariances use."""
        raise NotImplementedError

    def F_keys(self) -> list[int]:
        return []

    def F_dims(self) -> tuple:
        return ()

    def H_keys(self, k: int) -> list[int]:
        raise NotImplementedError

    def H_dims(self, k: int) -> tuple:
        raise NotImplementedError

    def F_lin(self, values: gtsam.Values, jac: bool):
        """(F_n, its transposed Jacobian (sum of F_dims, 9) or None)."""
        raise NotImplementedError

    def H_lin(self, values: gtsam.Values, k: int, jac: bool):
        """(H_n of the plane at position k, its transposed Jacobian (sum of H_dims(k), 9) or None)."""
        raise NotImplementedError

    # -- factors ----------------------------------------------------------------------------------
    def terms(self, x1: np.ndarray, x2: np.ndarray, off: np.ndarray, planes: list) -> dict:
        """The residual terms of the data factors, keyed by residual group (see
        :mod:`fhgraph.graph.noise`), from normalized points, the mask of points on no plane and
        the masks of the planes in position order. Built once per problem."""
        raise NotImplementedError

    def data_factors(self, terms: dict, noise: ResidualNoise) -> list:
        raise NotImplementedError

    def gauge_factors(self, gauge: dict, sigma: float, direction=None) -> list:
        """The gauge prior (one row per gauge freedom) anchored at the parameter set ``gauge``."""
        raise NotImplementedError

    def plane_residuals(self, terms: dict, params: dict) -> dict:
        """Per plane position k, the (2, N_k) homography residual rows r of (15) (normalized frame,
        not whitened) at a parameter set."""
        _, Hn = self.FH(params)
        out = {}
        for key, term in terms.items():
            if key == "planes":
                for ks, group in term:
                    r = group.residuals(np.array([Hn[k] for k in ks]))
                    out.update({k: r[:, sl] for k, sl in zip(ks, group.slices)})
            elif key not in ("off", "all"):
                out[key] = term.residuals(Hn[key])
        return out

    def distances(self, terms: dict, params: dict) -> dict:
        """Per residual group, the (N_g,) Sampson distances (normalized frame) at a parameter set."""
        out = {}
        if "off" in terms or "all" in terms:
            Fn, _ = self.FH(params)
            for key in ("off", "all"):
                if key in terms:
                    out[key] = np.abs(terms[key].residuals(Fn))
        for k, r in self.plane_residuals(terms, params).items():
            out[k] = np.hypot(r[0], r[1])
        return out

    def sigma_estimate(self, distances: dict, plane_ids: list) -> tuple[float, dict]:
        """A posteriori (sigma, per-group sigmas) in the normalized frame from the distances at
        the estimate: cost / degrees of freedom."""
        raise NotImplementedError


class JointModel(PairModel):
    """The joint models: e2 and a matrix variable (R or A) shared by F and every H_k, and v_k per plane."""

    method = "joint"

    def __init__(self, keys: Keys, n_planes: int, j: int = 2):
        super().__init__(keys, n_planes, j)
        self.full = self.parameterization == "full"
        self.mkey = keys.A if self.full else keys.R
        self.mdim = 9 if self.full else 6
        # transposed d vec(A) / d (A or R): rows of the identity for the entries that are parameters
        self._dA_T = _EYE9T if self.full else np.ascontiguousarray(par.selection_matrix(self.j).T)
        self._rsl = (slice(1, 3), slice(0, 3, 2), slice(0, 2))[self.j]  # the rows other than j

    # keys and dims
    def F_keys(self) -> list[int]:
        return [self.keys.e, self.mkey]

    def F_dims(self) -> tuple:
        return (2, self.mdim)

    def H_keys(self, k: int) -> list[int]:
        return [self.keys.e, self.mkey, self.keys.v(k)]

    def H_dims(self, k: int) -> tuple:
        return (2, self.mdim, 3)

    def variables(self, plane_ids: list) -> list[tuple[str, int, int]]:
        name = "A" if self.full else "R"
        return [("e", self.keys.e, 2), (name, self.mkey, self.mdim)] + \
            [(f"v[{pid}]", self.keys.v(k), 3) for k, pid in enumerate(plane_ids)]

    # evaluation
    def A_of(self, M: np.ndarray) -> np.ndarray:
        """A (3, 3) from the matrix variable's vector (R: rows other than j, row j zero)."""
        if self.full:
            return M.reshape(3, 3)
        A = np.zeros((3, 3))
        A[self._rsl] = M.reshape(2, 3)
        return A

    def F_lin(self, values: gtsam.Values, jac: bool):
        u = values.atUnit3(self.keys.e)
        e = u.point3()
        A = self.A_of(values.atVector(self.mkey))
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
        H = self.A_of(values.atVector(self.mkey)) - e[:, None] * v
        return H, (self.H_Dt(u, e, v) if jac else None)

    def H_Dt(self, u: gtsam.Unit3, e: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The transposed Jacobian (5 + mdim, 9) of vec(H) = vec(A - e v^T) by (e, R or A, v)."""
        m = self.mdim
        Dt = np.empty((5 + m, 9))
        Dt[:2] = (u.basis().T[:, :, None] * -v).reshape(2, 9)  # vec(-b v^T)
        Dt[2:2 + m] = self._dA_T
        Dt[2 + m:] = (_EYE3[:, None, :] * -e[None, :, None]).reshape(3, 9)  # vec(-e v^T) by v
        return Dt

    # values
    def values(self, params: dict) -> gtsam.Values:
        vals = gtsam.Values()
        vals.insert(self.keys.e, gtsam.Unit3(np.asarray(params["e"], dtype=float)))
        vals.insert(self.mkey, np.asarray(params["A" if self.full else "R"], dtype=float))
        for k, v in enumerate(params["v"]):
            vals.insert(self.keys.v(k), np.asarray(v, dtype=float))
        return vals

    def read(self, values: gtsam.Values) -> dict:
        return {"e": values.atUnit3(self.keys.e).point3(), ("A" if self.full else "R"): values.atVector(self.mkey),
                "v": [values.atVector(self.keys.v(k)) for k in range(self.n_planes)]}

    # factors
    def terms(self, x1, x2, off, planes) -> dict:
        t = {}
        if off.any():
            t["off"] = EpipolarTerm(x1[off], x2[off])
        if planes:
            groups = plane_groups([int(m.sum()) for m in planes])
            t["planes"] = [(ks, HomographyTerms([x1[planes[k]] for k in ks], [x2[planes[k]] for k in ks]))
                           for ks in groups]
        return t

    def data_factors(self, terms: dict, noise: ResidualNoise) -> list:
        out = []
        if "off" in terms:
            out.append(fac.epipolar_factor(self, terms["off"], noise.sigma_of("off"), noise.weights_of("off")))
        for ks, term in terms.get("planes", []):
            out += fac.homography_factors(self, term, ks, [noise.sigma_of(k) for k in ks],
                                          [noise.point_matrices(k, sl.stop - sl.start) for k, sl in zip(ks, term.slices)])
        return out

    def sigma_estimate(self, distances: dict, plane_ids: list) -> tuple[float, dict]:
        n = len(plane_ids)
        sizes = [len(distances[k]) for k in range(n)]
        cost = sum(float(np.sum(r**2)) for r in distances.values())
        dof = len(distances.get("off", ())) + 2 * sum(sizes) - (7 + 3 * n)
        if dof <= 0:
            raise ValueError(f"sigma='estimate': no redundancy ({dof} degrees of freedom); pass sigma in pixels")
        return float(np.sqrt(cost / dof)), {}


class JointReduced(JointModel):
    """The reduced joint model (eqs. 7, 9): e2, R (6), v_k; 9 + 3n parameters, 7 + 3n dof."""

    parameterization = "reduced"

    @classmethod
    def initialize(cls, keys, Fn, Hn):
        e, j, R, vs = par.algorithm1(_unit(Fn), [_unit(H) for H in Hn])
        return cls(keys, len(Hn), j), {"e": e, "R": R, "v": vs}

    def FH(self, params: dict):
        e = np.asarray(params["e"])
        return par.reduced_F(e, params["R"], self.j), [par.reduced_H(e, params["R"], v, self.j) for v in params["v"]]

    def gauge_factors(self, gauge, sigma, direction=None) -> list:
        return [fac.reduced_gauge(self.keys, gauge["R"], gauge["v"], sigma, direction)]


class JointFull(JointModel):
    """The full joint model (eqs. 3, 4): e2, A (9), vbar_k; 12 + 3n parameters, 7 + 3n dof."""

    parameterization = "full"

    @classmethod
    def initialize(cls, keys, Fn, Hn):
        e, j, R, vs = par.algorithm1(_unit(Fn), [_unit(H) for H in Hn])
        A, vbars = par.reduced_to_full(e, R, vs, j)
        return cls(keys, len(Hn), j), {"e": e, "A": A, "v": vbars}

    def FH(self, params: dict):
        e = np.asarray(params["e"])
        return par.full_F(e, params["A"]), [par.full_H(e, params["A"], v) for v in params["v"]]

    def gauge_factors(self, gauge, sigma, direction=None) -> list:
        return [fac.full_gauge(self.keys, gauge["e"], gauge["A"], sigma)]


class _FreeHomographies:
    """Shared by the models whose homographies are free 9-vectors h_k."""

    def H_keys(self, k: int) -> list[int]:
        return [self.keys.h(k)]

    def H_dims(self, k: int) -> tuple:
        return (9,)

    def H_lin(self, values: gtsam.Values, k: int, jac: bool):
        return values.atVector(self.keys.h(k)).reshape(3, 3), (_EYE9T if jac else None)

    def homography_factor(self, k: int, term: HomographyTerm, noise: ResidualNoise):
        return fac.homography_factor(self, k, term, noise.sigma_of(k), noise.point_matrices(k, len(term)))


class Separate(_FreeHomographies, PairModel):
    """The separate estimates (the paper's LM): F alone on every point (reduced form e2, R, no
    plane) and each H_k a free 9-vector on its own points; 7 + 8n dof."""

    method = "separate"
    independent = True

    def __init__(self, keys: Keys, n_planes: int, j: int = 2):
        super().__init__(keys, n_planes, j)
        self._F = JointReduced(keys, 0, j)  # F = [e]_x A_F of the reduced form

    @classmethod
    def initialize(cls, keys, Fn, Hn):
        e, j, R, _ = par.algorithm1(_unit(Fn), [])
        return cls(keys, len(Hn), j), {"e": e, "R": R, "h": [_unit(H).ravel() for H in Hn]}

    def F_keys(self) -> list[int]:
        return self._F.F_keys()

    def F_dims(self) -> tuple:
        return self._F.F_dims()

    def F_lin(self, values, jac):
        return self._F.F_lin(values, jac)

    def variables(self, plane_ids):
        return [("e", self.keys.e, 2), ("R", self.keys.R, 6)] + \
            [(f"h[{pid}]", self.keys.h(k), 9) for k, pid in enumerate(plane_ids)]

    def values(self, params):
        vals = gtsam.Values()
        vals.insert(self.keys.e, gtsam.Unit3(np.asarray(params["e"], dtype=float)))
        vals.insert(self.keys.R, np.asarray(params["R"], dtype=float))
        for k, h in enumerate(params["h"]):
            vals.insert(self.keys.h(k), np.asarray(h, dtype=float).ravel())
        return vals

    def read(self, values):
        return {"e": values.atUnit3(self.keys.e).point3(), "R": values.atVector(self.keys.R),
                "h": [values.atVector(self.keys.h(k)) for k in range(self.n_planes)]}

    def FH(self, params):
        F = par.reduced_F(np.asarray(params["e"]), params["R"], self.j)
        return F, [np.asarray(h).reshape(3, 3) for h in params["h"]]

    def terms(self, x1, x2, off, planes):
        t = {"all": EpipolarTerm(x1, x2)}
        for k, m in enumerate(planes):
            t[k] = HomographyTerm(x1[m], x2[m])
        return t

    def data_factors(self, terms, noise):
        out = [fac.epipolar_factor(self._F, terms["all"], noise.sigma_of("all"), noise.weights_of("all"))]
        return out + [self.homography_factor(k, terms[k], noise) for k in range(self.n_planes)]

    def gauge_factors(self, gauge, sigma, direction=None):
        out = [fac.reduced_gauge(self.keys, gauge["R"], [], sigma, direction)]
        return out + [fac.free_homography_gauge(self.keys.h(k), h, sigma) for k, h in enumerate(gauge["h"])]

    def sigma_estimate(self, distances, plane_ids):
        dof_F = len(distances["all"]) - 7
        if dof_F <= 0:
            raise ValueError("sigma='estimate': F has no redundancy (N - 7 <= 0); pass sigma in pixels")
        sig_F = float(np.sqrt(np.sum(distances["all"] ** 2) / dof_F))
        groups = {"all": sig_F}
        for k, pid in enumerate(plane_ids):
            dof = 2 * len(distances[k]) - 8
            if dof <= 0:
                raise ValueError(f"sigma='estimate': plane {pid} has no redundancy (2 N_k - 8 <= 0); pass sigma "
                                 "in pixels")
            groups[k] = float(np.sqrt(np.sum(distances[k] ** 2) / dof))
        return sig_F, groups


class SingleHomography(_FreeHomographies, PairModel):
    """One free homography h (9-vector) and no F: :func:`fhgraph.estimate_homography`; 8 dof."""

    method = "homography"
    independent = True
    has_F = False

    def __init__(self, keys: Keys, n_planes: int = 1, j: int = 2):
        super().__init__(keys, 1, j)

    @classmethod
    def initialize(cls, keys, Fn, Hn):
        return cls(keys), {"h": [_unit(Hn[0]).ravel()]}

    def F_lin(self, values, jac):
        return None, None

    def variables(self, plane_ids):
        return [("h", self.keys.h(0), 9)]

    def values(self, params):
        vals = gtsam.Values()
        vals.insert(self.keys.h(0), np.asarray(params["h"][0], dtype=float).ravel())
        return vals

    def read(self, values):
        return {"h": [values.atVector(self.keys.h(0))]}

    def FH(self, params):
        return None, [np.asarray(params["h"][0]).reshape(3, 3)]

    def terms(self, x1, x2, off, planes):
        return {0: HomographyTerm(x1, x2)}

    def data_factors(self, terms, noise):
        return [self.homography_factor(0, terms[0], noise)]

    def gauge_factors(self, gauge, sigma, direction=None):
        return [fac.free_homography_gauge(self.keys.h(0), gauge["h"][0], sigma)]

    def sigma_estimate(self, distances, plane_ids):
        dof = 2 * len(distances[0]) - 8
        if dof <= 0:
            raise ValueError("sigma='estimate': the homography has no redundancy (2 N - 8 <= 0); pass sigma in pixels")
        return float(np.sqrt(np.sum(distances[0] ** 2) / dof)), {}


def _as_K(K, name: str) -> np.ndarray:
    K = np.array(K, dtype=float)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)) or abs(np.linalg.det(K)) < 1e-300:
        raise ValueError(f"{name}: expected a finite invertible (3, 3) matrix, got {K!r}")
    K.flags.writeable = False
    return K


class Calibrated(PairModel):
    """Known intrinsics: R (Rot3), t (Unit3), n_k (3-vector) per plane; 5 + 3n parameters and dof.

    F = K2^-T [t]_x R K1^-1 and H_k = K2 (R + t n_k^T) K1^-1 (the conventions of
    :mod:`fhgraph.geometry.essential`: X2 = R X1 + t, |t| = 1, n_k^T X1 = 1 on plane k in baseline
    units), with K1, K2 the intrinsics in the pair's normalized frame (T1 K1, T2 K2 of the pixel
    intrinsics), so F and H_k are those of the normalized frame and the residuals are the Sampson
    errors (14), (15) of the uncalibrated models. Tangent spaces: R's rotation vector (right
    perturbation, ``R.retract(w) = R Exp(w)``), t's ``Unit3.basis()``, n_k's coordinates. Unit3 fixes
    the scale, so there is no gauge freedom. The keys are the joint models': ``keys.R`` holds the
    rotation, ``keys.e`` the translation direction (the epipole e2 of the calibrated rays), ``keys.v(k)`` n_k.
    """

    method = "joint"
    parameterization = "calibrated"
    calibrated = True

    def __init__(self, keys: Keys, n_planes: int, j: int = 2, *, K1, K2):
        super().__init__(keys, n_planes, j)
        self.K1, self.K2 = _as_K(K1, "K1"), _as_K(K2, "K2")
        self.iK1 = np.linalg.inv(self.K1)
        self.iK2T = np.linalg.inv(self.K2).T

    def with_keys(self, keys: Keys) -> PairModel:
        return type(self)(keys, self.n_planes, self.j, K1=self.K1, K2=self.K2)

    def restart(self, Fn, Hn):
        return None  # R, t, n_k are global coordinates: a restart from the same F, H_k starts where LM ended

    # -- initialization ---------------------------------------------------------------------------
    @classmethod
    def initialize(cls, keys, Fn, Hn, *, K1, K2, x1=None, x2=None):
        """(model, params) from normalized-frame F_n and H_k: E = K2^T F_n K1 projected, the (R, t) of
        its four decompositions that puts most (N, 2) normalized points x1, x2 in front of both
        cameras (all four candidates are equal without points: the first is taken), n_k by least
        squares from H_k given R, t."""
        E = ess.essential_from_F(Fn, K1, K2)
        if x1 is None:
            R, t = ess.decompose_essential(E)[0]
        else:
            R, t, _ = ess.select_pose(E, x1, x2, K1, K2)
        return cls.from_pose(keys, R, t, Hn, K1=K1, K2=K2)

    @classmethod
    def from_pose(cls, keys, R, t, Hn, *, K1, K2, normals=None):
        """(model, params) at the pose (R, t), n_k from ``normals`` where given (dict position -> n)
        and by least squares from H_k otherwise."""
        normals = normals or {}
        n = [np.asarray(normals[k], dtype=float) if k in normals else ess.normal_from_H(H, R, t, K1, K2)
             for k, H in enumerate(Hn)]
        return cls(keys, len(Hn), K1=K1, K2=K2), {"R": np.asarray(R, dtype=float), "t": _unit(np.asarray(t, float)),
                                                  "n": n}

    # -- values --------------------------------------------------------------------------------------
    def values(self, params: dict) -> gtsam.Values:
        vals = gtsam.Values()
        vals.insert(self.keys.R, gtsam.Rot3(np.asarray(params["R"], dtype=float)))
        vals.insert(self.keys.e, gtsam.Unit3(np.asarray(params["t"], dtype=float)))
        for k, n in enumerate(params["n"]):
            vals.insert(self.keys.v(k), np.asarray(n, dtype=float))
        return vals

    def read(self, values: gtsam.Values) -> dict:
        return {"R": values.atRot3(self.keys.R).matrix(), "t": values.atUnit3(self.keys.e).point3(),
                "n": [values.atVector(self.keys.v(k)) for k in range(self.n_planes)]}

    def FH(self, params: dict):
        R, t = np.asarray(params["R"]), np.asarray(params["t"])
        F = self.iK2T @ par.skew(t) @ R @ self.iK1
        return F, [self.K2 @ (R + np.outer(t, n)) @ self.iK1 for n in params["n"]]

    def epipole(self, params: dict) -> np.ndarray:
        """e2 = K2 t (normalized frame, unit): F^T e2 = 0 exactly."""
        return _unit(self.K2 @ np.asarray(params["t"]))

    def epipole_lin(self, params: dict):
        """(K2 t (3,), its Jacobian (3, total tangent dims) in the documented order)."""
        dims = sum(d for *_, d in self.variables(list(range(self.n_planes))))
        D = np.zeros((3, dims))
        D[:, 3:5] = self.K2 @ gtsam.Unit3(np.asarray(params["t"], dtype=float)).basis()
        return self.K2 @ np.asarray(params["t"]), D

    # -- tangent layout ---------------------------------------------------------------------------------
    def variables(self, plane_ids):
        return [("R", self.keys.R, 3), ("t", self.keys.e, 2)] + \
            [(f"n[{pid}]", self.keys.v(k), 3) for k, pid in enumerate(plane_ids)]

    def F_keys(self):
        return [self.keys.R, self.keys.e]

    def F_dims(self):
        return (3, 2)

    def H_keys(self, k):
        return [self.keys.R, self.keys.e, self.keys.v(k)]

    def H_dims(self, k):
        return (3, 2, 3)

    def F_lin(self, values, jac):
        R = values.atRot3(self.keys.R).matrix()
        u = values.atUnit3(self.keys.e)
        t = u.point3()
        RiK1 = R @ self.iK1
        F = self.iK2T @ par.skew(t) @ RiK1
        if not jac:
            return F, None
        Dt = np.empty((5, 9))
        Dt[:3] = ((self.iK2T @ par.skew(t) @ R) @ _GEN @ self.iK1).reshape(3, 9)  # R Exp(w): dR = R [w]_x
        Dt[3:] = u.basis().T @ (self.iK2T @ _GEN @ RiK1).reshape(3, 9)  # dt = B d
        return F, Dt

    def H_lin(self, values, k, jac):
        R = values.atRot3(self.keys.R).matrix()
        u = values.atUnit3(self.keys.e)
        t = u.point3()
        n = values.atVector(self.keys.v(k))
        H = self.K2 @ (R + np.outer(t, n)) @ self.iK1
        if not jac:
            return H, None
        Dt = np.empty((8, 9))
        Dt[:3] = ((self.K2 @ R) @ _GEN @ self.iK1).reshape(3, 9)
        m = self.iK1.T @ n  # (t n^T) K1^-1 = t m^T
        Dt[3:5] = ((self.K2 @ u.basis()).T[:, :, None] * m[None, None, :]).reshape(2, 9)
        Dt[5:] = ((self.K2 @ t)[None, :, None] * self.iK1[:, None, :]).reshape(3, 9)
        return H, Dt

    # -- factors --------------------------------------------------------------------------------------
    def terms(self, x1, x2, off, planes):
        t = {}
        if off.any():
            t["off"] = EpipolarTerm(x1[off], x2[off])
        for k, m in enumerate(planes):
            t[k] = HomographyTerm(x1[m], x2[m])
        return t

    def data_factors(self, terms, noise):
        out = []
        if "off" in terms:
            out.append(fac.epipolar_factor(self, terms["off"], noise.sigma_of("off"), noise.weights_of("off")))
        for k in range(self.n_planes):
            out.append(fac.homography_factor(self, k, terms[k], noise.sigma_of(k),
                                             noise.point_matrices(k, len(terms[k]))))
        return out

    def gauge_factors(self, gauge, sigma, direction=None):
        return []  # Unit3 t fixes the scale; R, t, n_k have no other freedom

    def sigma_estimate(self, distances, plane_ids):
        n = len(plane_ids)
        cost = sum(float(np.sum(r**2)) for r in distances.values())
        dof = len(distances.get("off", ())) + 2 * sum(len(distances[k]) for k in range(n)) - (5 + 3 * n)
        if dof <= 0:
            raise ValueError(f"sigma='estimate': no redundancy ({dof} degrees of freedom); pass sigma in pixels")
        return float(np.sqrt(cost / dof)), {}


class RotationOnly(Calibrated):
    """Known intrinsics and no translation: every point on H = K2 R K1^-1 (the infinite homography);
    R (Rot3) alone, 3 parameters, 2N - 3 dof. The problem's data carry one plane (position 0) holding
    every point."""

    has_F = False

    def __init__(self, keys: Keys, n_planes: int = 1, j: int = 2, *, K1, K2):
        super().__init__(keys, 1, j, K1=K1, K2=K2)

    @classmethod
    def initialize(cls, keys, Fn, Hn, *, K1, K2, x1=None, x2=None):
        """(model, params) from the homography H_n of all points: R the rotation nearest to K2^-1 H K1."""
        M = np.linalg.inv(K2) @ Hn[0] @ K1
        M = M / np.cbrt(np.linalg.det(M))
        return cls(keys, K1=K1, K2=K2), {"R": ess.nearest_rotation(M)}

    def values(self, params):
        vals = gtsam.Values()
        vals.insert(self.keys.R, gtsam.Rot3(np.asarray(params["R"], dtype=float)))
        return vals

    def read(self, values):
        return {"R": values.atRot3(self.keys.R).matrix()}

    def FH(self, params):
        return None, [self.K2 @ np.asarray(params["R"]) @ self.iK1]

    def epipole(self, params):
        return None

    def variables(self, plane_ids):
        return [("R", self.keys.R, 3)]

    def F_keys(self):
        return []

    def F_dims(self):
        return ()

    def F_lin(self, values, jac):
        return None, None

    def H_keys(self, k):
        return [self.keys.R]

    def H_dims(self, k):
        return (3,)

    def H_lin(self, values, k, jac):
        R = values.atRot3(self.keys.R).matrix()
        H = self.K2 @ R @ self.iK1
        return H, (((self.K2 @ R) @ _GEN @ self.iK1).reshape(3, 9) if jac else None)

    def terms(self, x1, x2, off, planes):
        return {0: HomographyTerm(x1, x2)}

    def sigma_estimate(self, distances, plane_ids):
        dof = 2 * len(distances[0]) - 3
        if dof <= 0:
            raise ValueError("sigma='estimate': no redundancy (2 N - 3 <= 0); pass sigma in pixels")
        return float(np.sqrt(np.sum(distances[0] ** 2) / dof)), {}


_MODELS = {("joint", "reduced"): JointReduced, ("joint", "full"): JointFull, ("separate", "reduced"): Separate,
           ("separate", "full"): Separate, ("homography", "reduced"): SingleHomography,
           ("joint", "calibrated"): Calibrated}


def model_class(method: str, parameterization: str = "reduced") -> type[PairModel]:
    """The model class of an estimate (``method`` "joint", "separate" or "homography";
    ``parameterization`` "reduced" or "full", used by the joint models only; "calibrated" with
    method "joint": :class:`Calibrated`, which is built with the intrinsics)."""
    try:
        return _MODELS[(method, parameterization)]
    except KeyError:
        raise ValueError(f"method, parameterization: no model for {method!r}, {parameterization!r}") from None
