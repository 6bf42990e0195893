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
    ROTATION_ONLY: calibrated (K given), the matches show no translation (a rotation about the camera
    centre explains them better, by GRIC, and fits at least half of them within the 99% bound of (15) at
    the noise): R estimated, F, e2, E, t None, n empty, every H[k] the infinite homography.
    PLANAR_AMBIGUOUS: calibrated, one plane and no point off it: the homography's two decompositions
    with every point in front of both cameras fit equally; the one with the lower cost is returned,
    the other in ``alternatives``.
    HOMOGRAPHY_ONLY: ``labels=None`` without intrinsics, and one homography holds the matches: the
    others show no parallax (fewer than a plane needs on the epipolar lines of one F = [e2]x H, or no
    more than chance; a planar scene or a pure rotation, with wrong matches that an arbitrary F would
    fit), so F is not determined. F and e2 are None;
    H[0] is the homography refined alone (Sampson LM (15)) on its matches (labels 0, the others -2),
    with its covariance (``covariance_H(0)``, ``covariance_transfer(0, x)``).
    """

    CONVERGED = "converged"
    MAX_ITERATIONS = "max_iterations"
    NO_PROGRESS = "no_progress"
    FEW_INLIERS = "few_inliers"
    LINEAR = "linear"
    ROTATION_ONLY = "rotation_only"
    PLANAR_AMBIGUOUS = "planar_ambiguous"
    HOMOGRAPHY_ONLY = "homography_only"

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
        labels: (N,) plane id per point, -1 = a match on no plane, -2 = an outlier (a wrong match,
            left out of the estimate; passing these labels back in keeps it out).
        inliers: (N,) bool, False exactly where labels are -2.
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
            With ``labels=None``, iterations, initial_cost, final_cost, cost_history and robust_cost
            are those of the last refinement, on its own matches (with sigma="auto": the matches
            within the epipolar bound of the measured noise, each plane by its flat core; see
            ``fhgraph.estimate``), while labels and residuals cover all matches: the (16) cost of the
            returned labelling is sum(residuals[inliers] ** 2), which can exceed final_cost.
        method, parameterization, sigma: as estimated (sigma in pixels; parameterization
            "calibrated" with K1, K2).
        E, R, t, n: calibrated estimates only (K1, K2 given; else None): E = [t]_x R (3, 3); R (3, 3)
            rotation and t (3,) unit translation with X2 = R X1 + t (OpenCV's ``recoverPose``
            convention); n: dict plane id -> (3,) with n^T X1 = 1 on the plane (camera 1's frame,
            baseline units). Then F = K2^-T E K1^-1 and H[k] ~ K2 (R + t n_k^T) K1^-1 exactly.
        alternatives: other solutions that fit as well (see ``Status.PLANAR_AMBIGUOUS``), a list of
            results, or None.
        relief: dict plane id -> tau_k, pixels: the relief of each plane that the joint estimate
            modelled (0 = flat, the paper's model; :mod:`fhgraph.geometry.relief`); {} for the
            separate and linear methods.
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
    relief: dict = field(default_factory=dict)
    E: np.ndarray | None = None
    R: np.ndarray | None = None
    t: np.ndarray | None = None
    n: dict | None = None
    alternatives: list | None = None
    _state: object = field(default=None, repr=False, compare=False)

    # -- uncertainty (first order, from gtsam.Marginals; see fhgraph.uncertainty) -----------------
    def covariance_pose(self) -> np.ndarray:
        """(5, 5) covariance of the calibrated pose on its tangent space: the rotation vector w
        (radians, R_perturbed = R Exp(w)) then t in Unit3's local basis at t
        (``gtsam.Unit3(self.t).basis()``, radians); (3, 3) of w alone for ``Status.ROTATION_ONLY``."""
        if self.R is None:
            raise ValueError("covariance_pose: not a calibrated estimate; pass K1, K2 (or K) to fhgraph.estimate")
        return self._solution().covariance_pose()

    def covariance_normal(self, k) -> np.ndarray:
        """(3, 3) covariance of ``self.n[k]`` (baseline units^-1 squared) of a calibrated joint estimate."""
        if self.R is None:
            raise ValueError("covariance_normal: not a calibrated estimate; pass K1, K2 (or K) to fhgraph.estimate")
        return self._solution().covariance_normal(k)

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

    def summary(self, covariance: bool = True) -> str:
        """A dozen readable lines: matches, inliers, outliers, planes and their points, sigma, status,
        F and e2 (with its 1-sigma ellipse when ``covariance`` and the query succeeds); see
        :func:`fhgraph.summary.two_view_summary`."""
        from .summary import two_view_summary

        return two_view_summary(self, covariance=covariance)

    def __repr__(self) -> str:
        return self.summary(covariance=False)  # a repr builds no gtsam.Marginals

    def to_dict(self) -> dict:
        """JSON-ready dict: matrices as nested lists, plane ids as strings."""
        out = {
            "F": None if self.F is None else self.F.tolist(),
            "H": {str(k): v.tolist() for k, v in self.H.items()},
            "e2": None if self.e2 is None else self.e2.tolist(),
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
            "relief": {str(k): float(v) for k, v in self.relief.items()},
            "method": self.method,
            "parameterization": self.parameterization,
            "sigma": float(self.sigma),
        }
        # calibrated estimates (None otherwise)
        out.update({"E": None if self.E is None else self.E.tolist(), "R": None if self.R is None else self.R.tolist(),
                    "t": None if self.t is None else self.t.tolist(),
                    "n": None if self.n is None else {str(k): v.tolist() for k, v in self.n.items()},
                    "alternatives": None if self.alternatives is None else [a.to_dict() for a in self.alternatives]})
        return out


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
