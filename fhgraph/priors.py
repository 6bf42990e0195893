"""Priors: factors in the same graph as the data, so they move the estimate and its covariance.

Their cost is reported apart from ``final_cost`` (as ``prior_cost``). Every prior also says what it
means for the pair with its two views exchanged (``swapped()``: :class:`fhgraph.ViewGraph` stores
a pair (j, i) as (i, j) with the points swapped): a prior on e2 becomes one on the epipole in view 1,
e1 (F e1 = 0), and a homography prior H one on the inverse homography, H_(i,j) ~ H^-1.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import gtsam
import numpy as np

from .graph import factors as fac

__all__ = ["EpipolePrior", "HomographyPrior"]


def _floats(value, name: str) -> np.ndarray:
    """A float array, or a TypeError naming the argument."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected numbers, got {type(value).__name__} {value!r:.40}") from None


@dataclass(frozen=True)
class EpipolePrior:
    """Prior knowledge of the epipole e2 in view 2.

    Either ``e2`` (2,) in pixels with ``cov`` (2, 2) in pixels squared, or ``e2`` (3,) homogeneous
    (pixel frame; it may be at infinity) with ``cov`` (2, 2) in the tangent space of the unit sphere
    at e2/|e2|, in the basis ``gtsam.Unit3(e2).basis()`` (radians squared).
    """

    e2: np.ndarray
    cov: np.ndarray

    def __post_init__(self):
        e2, cov = _floats(self.e2, "e2"), _floats(self.cov, "cov")
        if e2.shape not in ((2,), (3,)) or not np.all(np.isfinite(e2)) or (e2.shape == (3,) and not e2.any()):
            raise ValueError(f"e2: expected a finite (2,) pixel position or a non-zero (3,) homogeneous vector, "
                             f"got shape {e2.shape}")
        if cov.shape != (2, 2) or not np.all(np.isfinite(cov)) or not np.allclose(cov, cov.T) \
                or np.any(np.linalg.eigvalsh(0.5 * (cov + cov.T)) <= 0):
            raise ValueError(f"cov: expected a symmetric positive definite (2, 2) matrix, got {cov.tolist()}")
        object.__setattr__(self, "e2", e2)
        object.__setattr__(self, "cov", cov)

    @property
    def homogeneous(self) -> bool:
        return self.e2.shape == (3,)

    def factors(self, problem) -> list:
        """The prior's factor in ``problem``'s graph (a :class:`fhgraph.graph.problem.PairProblem`)."""
        return [fac.epipole_prior_factor(problem.keys, problem.frame.T2, self.e2, self.cov, self.homogeneous)]

    def swapped(self) -> "_EpipoleInView1Prior":
        """The same knowledge for the pair with its views exchanged: a prior on its e1 (F e1 = 0)."""
        return _EpipoleInView1Prior(self)


@dataclass(frozen=True)
class HomographyPrior:
    """Prior knowledge of plane ``plane``'s homography ``H`` (pixels, x2 ~ H x1).

    ``sigma`` (pixels): the standard deviation, per coordinate and independent, of where the estimated
    H puts the four corners of the bounding box of the plane's points in view 1, around where ``H``
    puts them. Four transferred corners fix the 8 degrees of freedom of a homography, so this is a
    full prior on H_k, with a meaning that does not depend on how H is scaled.
    """

    plane: int
    H: np.ndarray
    sigma: float

    def __post_init__(self):
        H = _floats(self.H, "H")
        if H.shape != (3, 3) or not np.all(np.isfinite(H)) or abs(np.linalg.det(H)) < 1e-300:
            raise ValueError(f"H: expected a finite non-singular (3, 3) homography, got shape {H.shape}")
        if isinstance(self.plane, bool) or not isinstance(self.plane, (int, np.integer)) or self.plane < 0:
            raise ValueError(f"plane: expected a plane id >= 0, got {self.plane!r}")
        s = self.sigma
        if isinstance(s, bool) or not isinstance(s, (int, float, np.floating)) or not np.isfinite(s) or s <= 0:
            raise ValueError(f"sigma: expected a positive number of pixels, got {s!r}")
        object.__setattr__(self, "H", H)

    def factors(self, problem) -> list:
        """The prior's factor in ``problem``'s graph (a :class:`fhgraph.graph.problem.PairProblem`)."""
        if self.plane not in problem.plane_ids:
            raise ValueError(f"HomographyPrior: plane {self.plane} is not among the labelled planes "
                             f"{problem.plane_ids}")
        k = problem.plane_ids.index(self.plane)
        # the bounding box of the plane's points in view 1, in pixels
        xp = problem.frame.points1_to_pixels(problem.data.x1[problem.data.labels == self.plane])
        lo, hi = xp.min(axis=0), xp.max(axis=0)
        corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
        return [fac.homography_prior_factor(problem.model, k, problem.frame.T1, problem.frame.T2, corners, self.H,
                                            float(self.sigma))]

    def swapped(self) -> "_InverseHomographyPrior":
        """The same knowledge for the pair with its views exchanged: a prior on its H_k ~ H^-1, with
        sigma still on the transfers, by the exchanged pair's H_k^-1, of the corners of the bounding
        box of the plane's points in its view 2 (this prior's view 1)."""
        return _InverseHomographyPrior(self)


def _unit_or_pixel_residual(w, dw, mean, homogeneous, H_out, Dt, dims):
    """The residual of a point prior on pixel-frame homogeneous w (3,) with d w / d vec(F or H) dw (3, 9):
    the pixel position minus ``mean``, or the tangent-space difference on the unit sphere (as
    :func:`fhgraph.graph.factors.epipole_prior_factor`); fills GTSAM's blocks from Dt (dims, 9)."""
    if homogeneous:
        n = np.linalg.norm(w)
        q = w / n
        sgn = 1.0 if q @ mean >= 0 else -1.0
        B = gtsam.Unit3(mean).basis()
        r, J = sgn * (B.T @ q), sgn * B.T @ ((np.eye(3) - np.outer(q, q)) / n)
    else:
        p, Jp = fac.dehomogenize(w[None])
        r, J = p[0] - mean, Jp[0]
    if H_out is not None:
        _blocks(H_out, J @ dw, Dt, dims)
    return r


def _blocks(H_out, dr, Dt, dims):
    """GTSAM's Jacobian blocks from d r / d vec(M) (rows, 9) and the model's transposed Jacobian Dt."""
    full = dr @ Dt.T
    i = 0
    for n, d in enumerate(dims):
        H_out[n] = full[:, i:i + d]
        i += d


def _e1_error(model, iT1, mean, homogeneous, this, values, H):
    Fn, Dt = model.F_lin(values, H is not None)
    U, S, Vt = np.linalg.svd(Fn)
    e = Vt[2]  # F_n e = 0; the pixel epipole is T1^-1 e (F = T2^T F_n T1)
    # d e = -F^+ dF e (F rank 2, |e| = 1): d e / d vec(F) = -F^+ kron(I3, e^T), F^+ of rank 2
    pinv = Vt[:2].T @ np.diag(1.0 / S[:2]) @ U[:, :2].T
    dw = -iT1 @ pinv @ np.kron(np.eye(3), e[None, :])
    return _unit_or_pixel_residual(iT1 @ e, dw, mean, homogeneous, H, Dt, model.F_dims())


@dataclass(frozen=True)
class _EpipoleInView1Prior:
    """An :class:`EpipolePrior` on e2 of a pair (j, i), expressed on the stored pair (i, j): a prior on
    its epipole in view 1, e1 (F e1 = 0), with the same mean and covariance."""

    prior: EpipolePrior

    def factors(self, problem) -> list:
        p = self.prior
        mean = p.e2 / np.linalg.norm(p.e2) if p.homogeneous else p.e2
        noise = gtsam.noiseModel.Gaussian.Covariance(p.cov)
        model = problem.model
        return [gtsam.CustomFactor(noise, model.F_keys(), partial(_e1_error, model, problem.frame.iT1, mean,
                                                                 p.homogeneous))]

    def swapped(self) -> EpipolePrior:
        return self.prior


def _inverse_h_error(model, k, iT1, T2, X, target, this, values, H):
    Hn, Dt = model.H_lin(values, k, H is not None)
    G = np.linalg.inv(Hn)  # pixel H^-1 = T1^-1 H_n^-1 T2 (H = T2^-1 H_n T1)
    A = iT1 @ G
    Z = X @ (G @ T2).T  # (M, 3): H_n^-1 T2 x for the corners x
    p, Jp = fac.dehomogenize(Z @ iT1.T)
    r = (p - target).ravel()
    if H is not None:
        # d(A H_n^-1 ... ) : d y = -T1^-1 G dH_n G T2 x = -A dH_n z, so d y / d vec(H_n) = -kron(A, z^T)
        dy = -np.einsum("ab,mc->mabc", A, Z).reshape(len(X), 3, 9)
        _blocks(H, np.einsum("mij,mjk->mik", Jp, dy).reshape(2 * len(X), 9), Dt, model.H_dims(k))
    return r


@dataclass(frozen=True)
class _InverseHomographyPrior:
    """A :class:`HomographyPrior` H (view 1 -> view 2) of a pair (j, i), expressed on the stored pair (i, j):
    its H_k^-1 puts the corners of the bounding box of the plane's points in its view 2 within sigma of
    where H puts them (in its view 1, pixels): exactly the prior's residual, seen from the other side."""

    prior: HomographyPrior

    def factors(self, problem) -> list:
        p = self.prior
        if p.plane not in problem.plane_ids:
            raise ValueError(f"HomographyPrior: plane {p.plane} is not among the labelled planes {problem.plane_ids}")
        k = problem.plane_ids.index(p.plane)
        iT2 = problem.frame.iT2  # a similarity: view 2's normalized points back to pixels
        xp = problem.data.x2[problem.data.labels == p.plane] @ iT2[:2, :2].T + iT2[:2, 2]
        lo, hi = xp.min(axis=0), xp.max(axis=0)
        X = np.array([[lo[0], lo[1], 1.0], [hi[0], lo[1], 1.0], [hi[0], hi[1], 1.0], [lo[0], hi[1], 1.0]])
        y = X @ p.H.T
        target = y[:, :2] / y[:, 2:3]
        noise = gtsam.noiseModel.Isotropic.Sigma(2 * len(X), float(p.sigma))
        model = problem.model
        return [gtsam.CustomFactor(noise, model.H_keys(k), partial(_inverse_h_error, model, k, problem.frame.iT1,
                                                                  problem.frame.T2, X, target))]

    def swapped(self) -> HomographyPrior:
        return self.prior
