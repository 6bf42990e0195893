"""Chi-square inlier bounds on the Sampson errors (14) of F and (15) of H.

Thresholds follow from the noise level sigma (pixels, isotropic, per coordinate, both images) and a
probability ``level``: for a correct model, (14) / sigma^2 is chi-square with 1 degree of freedom and
(15) / sigma^2 chi-square with 2, to first order (H&Z Sec. 4.7.1, 11.4.3). So a point is an inlier of

* F when its Sampson error (14) is below t_F = sigma^2 chi2_1(level) (6.63 sigma^2 at level 0.99),
* H when its Sampson error (15) is below t_H = sigma^2 chi2_2(level) = -2 ln(1 - level) sigma^2
  (9.21 sigma^2 at level 0.99),

and a true inlier is rejected with probability 1 - level.
"""

from __future__ import annotations

import math
from statistics import NormalDist

from .. import _checks as chk

__all__ = ["chi2_quantile", "inlier_thresholds"]


def chi2_quantile(level: float, dof: int) -> float:
    """Quantile of the chi-square distribution with ``dof`` in {1, 2} degrees of freedom at ``level``.

    dof 1: (Phi^-1((1 + level) / 2))^2; dof 2: -2 ln(1 - level) (closed forms, no scipy needed).
    """
    level = chk.check_probability(level, "level")
    if dof == 1:
        return NormalDist().inv_cdf(0.5 + 0.5 * level) ** 2
    if dof == 2:
        return -2.0 * math.log1p(-level)
    raise ValueError(f"dof: expected 1 or 2, got {dof!r}")


def inlier_thresholds(sigma=1.0, level=0.99) -> tuple[float, float]:
    """Inlier bounds (pixels^2) on the Sampson errors (14) of F and (15) of H.

    Args:
        sigma: noise standard deviation in pixels (per coordinate, both images), > 0.
        level: probability that a true inlier passes, in (0, 1).

    Returns:
        (t_F, t_H) = (sigma^2 chi2_1(level), sigma^2 chi2_2(level)), see :func:`chi2_quantile`.
    """
    sigma = chk.check_sigma(sigma)
    return sigma**2 * chi2_quantile(level, 1), sigma**2 * chi2_quantile(level, 2)
