"""Priors: factors in the same graph as the data, so they move the estimate and its covariance.

Their cost is reported apart from ``final_cost`` (as ``prior_cost``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .graph import factors as fac

__all__ = ["EpipolePrior", "HomographyPrior"]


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
        e2 = np.asarray(self.e2, dtype=float)
        cov = np.asarray(self.cov, dtype=float)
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
        H = np.asarray(self.H, dtype=float)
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
