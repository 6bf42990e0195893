"""``fhgraph.estimate_homography``: one homography alone (e.g. when every point lies on one plane)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import _checks as chk
from ._errors import DegenerateError
from ._graph import PairProblem
from ._solve import Status, solve
from .geometry import common_scale_transforms, dlt_homography, normalize_matrix, sampson_H, to_homogeneous
from .options import as_options

__all__ = ["HomographyResult", "estimate_homography"]


@dataclass
class HomographyResult:
    """A homography estimated alone.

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
    _state: dict = field(default=None, repr=False, compare=False)

    def covariance_H(self) -> np.ndarray:
        """(9, 9) covariance of vec(H) (row-major) for ``self.H``; rank 8."""
        from . import uncertainty

        return uncertainty.covariance_H(self, 0)

    def covariance_transfer(self, x) -> np.ndarray:
        """(M, 2, 2) covariance (px^2) of the transfers H x of (M, 2) pixel points x of view 1."""
        from . import uncertainty

        return uncertainty.covariance_transfer(self, 0, x)

    def to_dict(self) -> dict:
        return {"H": self.H.tolist(), "residuals": self.residuals.tolist(), "status": str(self.status),
                "iterations": int(self.iterations), "initial_cost": float(self.initial_cost),
                "final_cost": float(self.final_cost), "cost_history": [float(c) for c in self.cost_history],
                "method": self.method, "sigma": float(self.sigma)}


def estimate_homography(x1, x2, *, method: str = "lm", sigma=1.0, initial=None, options=None) -> HomographyResult:
    """Estimate one homography x2 ~ H x1 from (N, 2) pixel matches, N >= 4.

    ``method="lm"``: normalized DLT, then Sampson LM (15) in a common-scale normalized frame;
    ``method="linear"``: the normalized DLT alone. ``initial``: optional (3, 3) warm start.
    """
    x1, x2 = chk.check_pair(x1, x2)
    method = chk.check_choice(method, "method", ("lm", "linear"))
    sigma = chk.check_sigma(sigma)
    opts = as_options(options)
    if len(x1) < 4:
        raise ValueError(f"x1, x2: a homography needs at least 4 point matches, got {len(x1)}")
    for x, name in ((x1, "view 1"), (x2, "view 2")):
        sv = np.linalg.svd(x - x.mean(axis=0), compute_uv=False)
        if sv[1] / np.sqrt(len(x)) <= 1e-9 * max(sv[0], 1e-300):
            raise DegenerateError(f"the points are collinear in {name}: the homography is not determined")
    from ._estimate import _design_rank

    if _design_rank(x1, x2, 2) < 8:
        raise DegenerateError(f"the {len(x1)} matches do not determine a homography (fewer than 4 in general "
                              "position, e.g. all but one collinear, or repeated points)")
    H0 = normalize_matrix(chk.check_matrix3(initial, "initial")) if initial is not None else dlt_homography(x1, x2)
    if method == "linear":
        res = np.sqrt(sampson_H(H0, x1, x2))
        c = float(np.sum(res**2))
        return HomographyResult(H=H0, residuals=res, status=Status.LINEAR, iterations=0, initial_cost=c,
                                final_cost=c, cost_history=[c], method="linear", sigma=sigma)
    T1, T2, s = common_scale_transforms(x1, x2)
    x1n = (to_homogeneous(x1) @ T1.T)[:, :2]
    x2n = (to_homogeneous(x2) @ T2.T)[:, :2]
    Hn = T2 @ H0 @ np.linalg.inv(T1)
    params = {"h": [(Hn / np.linalg.norm(Hn)).ravel()]}
    problem = PairProblem(x1=x1n, x2=x2n, labels=np.zeros(len(x1), int), plane_ids=[0], sigma=sigma * s,
                          method="homography", parameterization="reduced", j=2, gauge=params, T1=T1, T2=T2)
    out = solve(problem.graph(), problem.values(params), opts)
    final = problem.read(out.values)
    H = normalize_matrix(np.linalg.solve(T2, final["h"][0].reshape(3, 3) @ T1))
    res = np.sqrt(sampson_H(H, x1, x2))
    c0 = float(np.sum(sampson_H(H0, x1, x2)))
    problem.release()  # the result keeps the points, not the residual terms' caches
    return HomographyResult(H=H, residuals=res, status=out.status, iterations=out.iterations, initial_cost=c0,
                            final_cost=float(np.sum(res**2)), cost_history=[2 * c * sigma**2 for c in out.history],
                            method="lm", sigma=sigma,
                            _state={"problem": problem, "params": final, "T1": T1, "T2": T2, "s": s, "cov_scale": 1.0})
