"""The results of fhgraph's estimates and their status: plain data, with covariance queries.

A result holds numpy arrays and numbers only; its covariance methods ask the solution it carries
(:class:`fhgraph.uncertainty.Solution`, private, built by the estimator; None for linear estimates),
which builds ``gtsam.Marginals`` at the first query and keeps it (not pickled).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, fields

import numpy as np

__all__ = ["Status", "TwoViewResult", "HomographyResult"]


class Status(str, enum.Enum):
    """How an estimate ended: one enum for every outcome of every estimator (``str(status)`` is its value).

    CONVERGED: the solver's convergence test passed (the cost changed by less than the relative or
    absolute tolerance, or fell below the error tolerance).
    MAX_ITERATIONS: the solver stopped at ``max_iterations`` before its convergence test passed.
    NO_PROGRESS: the solver gave up because no step lowered the cost even with the damping at
    ``lambda_upper_bound`` (for instance ``lambda_initial`` at or above it: no step is ever tried); the
    estimate is where it stopped (the initial values when ``iterations == 0``), not a minimum.
    FEW_INLIERS: the robust loss left too few points to trust the estimate (whether or not the solver
    converged; it takes precedence over CONVERGED and MAX_ITERATIONS): fewer than half of all points,
    or fewer than a model's minimum, kept an IRLS weight above 0.1 (the minimum: 4 points per plane
    and, on no plane, 8 when no plane is labelled, 2 with one plane; for method="separate" also 8
    points in all for F). Typically the loss's scale is below the noise; its covariances may not exist
    (DegenerateError) or be too small.
    LINEAR: a closed-form estimate (method="linear"), no iterations.
    """

    CONVERGED = "converged"
    MAX_ITERATIONS = "max_iterations"
    NO_PROGRESS = "no_progress"
    FEW_INLIERS = "few_inliers"
    LINEAR = "linear"

    def __str__(self) -> str:
        return self.value


def _same(a, b) -> bool:
    """Exact equality of result fields: arrays by value (shape and entries), dicts entry by entry."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape and \
            bool(np.array_equal(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return bool(a == b)


class _ResultBase:
    """Equality by the public fields' values (arrays compared exactly); the solution is not compared."""

    def __eq__(self, other):
        if type(other) is not type(self):
            return NotImplemented
        return all(_same(getattr(self, f.name), getattr(other, f.name)) for f in fields(self) if f.compare)

    __hash__ = None

    def _solution(self):
        if self._state is None:
            raise ValueError(f"covariance: method={self.method!r} estimates carry no covariance (they are closed-form, "
                             "not maximum-likelihood estimates); use method='joint' or 'separate'")
        return self._state


@dataclass(eq=False)
class TwoViewResult(_ResultBase):
    """F, the plane homographies and how the estimate went.

    Attributes:
        F: (3, 3), x2^T F x1 = 0 in pixels, unit Frobenius norm, entry of largest magnitude positive.
        H: dict plane id -> (3, 3), x2 ~ H x1 in pixels, normalized like F.
        e2: (3,) epipole in view 2, homogeneous unit vector (F^T e2 = 0), largest entry positive.
        labels: (N,) plane id per point, -1 = on no plane.
        inliers: (N,) bool, all True when labels were given.
        residuals: (N,) pixels: the Sampson distance of the term each point contributes to (16),
            sqrt of (14) for points on no plane and of (15) for points on a plane.
        status: :class:`Status`.
        iterations: LM iterations.
        initial_cost, final_cost: sum of (14) over points on no plane plus sum of (15) over plane
            points, pixels squared (not halved), at the initial values and at the estimate.
        cost_history: the optimized objective after each iteration (initial first), pixels squared;
            it includes prior terms; for "separate" it is the sum of the separate objectives (F on
            all points plus each H on its plane).
        prior_cost: the priors' part of the objective at the estimate (sum of squared whitened
            residuals times sigma^2, pixels squared), reported apart from final_cost.
        robust_cost: with a robust loss, sum_i rho(residuals_i), pixels squared (0 without one).
        method, parameterization, sigma: as estimated (sigma in pixels).
    """

    F: np.ndarray
    H: dict
    e2: np.ndarray
    labels: np.ndarray
    inliers: np.ndarray
    residuals: np.ndarray
    status: Status
    iterations: int
    initial_cost: float
    final_cost: float
    cost_history: list
    method: str
    parameterization: str
    sigma: float
    prior_cost: float = 0.0
    robust_cost: float = 0.0
    _state: object = field(default=None, repr=False, compare=False)

    # -- uncertainty (first order, from gtsam.Marginals; see fhgraph.uncertainty) -----------------
    def covariance_F(self) -> np.ndarray:
        """(9, 9) covariance of vec(F) (row-major) for ``self.F`` (unit norm, sign fixed); rank 7."""
        return self._solution().covariance_F()

    def covariance_H(self, k) -> np.ndarray:
        """(9, 9) covariance of vec(H_k) (row-major) for ``self.H[k]``; rank 8."""
        return self._solution().covariance_H(k)

    def covariance_e2(self, homogeneous: bool = False) -> np.ndarray:
        """(2, 2) covariance of the epipole in view 2: pixel position (px^2), or with
        ``homogeneous=True`` on the unit sphere at ``self.e2`` in the basis ``gtsam.Unit3(self.e2).basis()``."""
        return self._solution().covariance_e2(homogeneous)

    def covariance_transfer(self, k, x) -> np.ndarray:
        """(M, 2, 2) covariance (px^2) of the transfers H_k x of (M, 2) pixel points x of view 1."""
        return self._solution().covariance_transfer(k, x)

    def marginals(self):
        """(gtsam.Marginals, {name: key}) at the estimate; names "e", "R" or "A", "v[k]" or "h[k]".

        The variables live in the normalized frame (``fhgraph.uncertainty`` documents the order,
        the tangent spaces and the gauge prior in the graph).
        """
        return self._solution().marginals()

    def to_dict(self) -> dict:
        """JSON-ready dict: matrices as nested lists, plane ids as strings."""
        return {
            "F": self.F.tolist(),
            "H": {str(k): v.tolist() for k, v in self.H.items()},
            "e2": self.e2.tolist(),
            "labels": self.labels.tolist(),
            "inliers": self.inliers.tolist(),
            "residuals": self.residuals.tolist(),
            "status": str(self.status),
            "iterations": int(self.iterations),
            "initial_cost": float(self.initial_cost),
            "final_cost": float(self.final_cost),
            "cost_history": [float(c) for c in self.cost_history],
            "prior_cost": float(self.prior_cost),
            "robust_cost": float(self.robust_cost),
            "method": self.method,
            "parameterization": self.parameterization,
            "sigma": float(self.sigma),
        }


@dataclass(eq=False)
class HomographyResult(_ResultBase):
    """A homography estimated alone (:func:`fhgraph.estimate_homography`).

    Attributes:
        H: (3, 3), x2 ~ H x1 in pixels, unit Frobenius norm, entry of largest magnitude positive.
        residuals: (N,) Sampson distances (sqrt of (15)) in pixels.
        status, iterations, initial_cost, final_cost (sum of (15), px^2), cost_history, method
        ("lm" or "linear"), sigma (pixels).
    """

    H: np.ndarray
    residuals: np.ndarray
    status: Status
    iterations: int
    initial_cost: float
    final_cost: float
    cost_history: list
    method: str
    sigma: float
    _state: object = field(default=None, repr=False, compare=False)

    def covariance_H(self) -> np.ndarray:
        """(9, 9) covariance of vec(H) (row-major) for ``self.H``; rank 8."""
        return self._solution().covariance_H(0)

    def covariance_transfer(self, x) -> np.ndarray:
        """(M, 2, 2) covariance (px^2) of the transfers H x of (M, 2) pixel points x of view 1."""
        return self._solution().covariance_transfer(0, x)

    def to_dict(self) -> dict:
        """JSON-ready dict: H as nested lists."""
        return {"H": self.H.tolist(), "residuals": self.residuals.tolist(), "status": str(self.status),
                "iterations": int(self.iterations), "initial_cost": float(self.initial_cost),
                "final_cost": float(self.final_cost), "cost_history": [float(c) for c in self.cost_history],
                "method": self.method, "sigma": float(self.sigma)}
