"""The relief of a plane that is not flat: its direction in the Sampson residual (15) and its variance.

Model. A point on plane k is x2 = H_k x1 plus noise plus a parallax displacement (plane + parallax,
H&Z Sec. 13.3): the match (x1, x2), a point of the 4-dimensional joint image space, leaves the
2-dimensional variety of H_k but stays on the 3-dimensional variety of F (a point off the plane is
still on its epipolar lines). To first order such displacements are the moves of x1 along its
epipolar line l1 = F^T x2 and of x2 along l2 = F x1 (directions D1 = (d1, 0), D2 = (0, d2) in the
joint space; either keeps x2^T F x1 = 0).

The homography Sampson error (15) of a point is |r|^2 with r = L^-1 eps, eps the two rows of
[x2]_x H x1, J = d eps / d(x1, x2) and L L^T = J J^T (:class:`fhgraph.geometry.sampson.HomographyTerm`;
rows of L^-1 J are orthonormal, so r is the displacement of the match from the H-variety in pixels).
A displacement D of the match moves r by L^-1 J D. J vanishes on the H-variety's tangent, and the
F-variety's tangent is that plus one direction, so L^-1 J D1 and L^-1 J D2 are parallel: both give
one unit vector u in the plane of r, the **relief direction** (:func:`relief_directions`: the
dominant direction of the two, which also holds where noise makes them slightly non-parallel). The
component of r along u is what a plane's relief can produce; the component across u (n = u rotated
by 90 degrees) can only come from noise or from a wrong F - it is the point's epipolar information.

With isotropic noise sigma on all four coordinates and a relief displacement of variance tau_k^2
(pixels^2, the squared distance of the noise-free match from the H-variety, measured in the joint
space), r has covariance

    C = sigma^2 I + tau_k^2 u u^T,

so tau_k is the RMS Sampson distance (15) of plane k's noise-free points to their own homography,
tau_k = 0 is the paper's model, and tau_k -> infinity leaves each plane point only its across
component: one epipolar constraint, as the separate F has. The model does not depend on which view
is called 1: the joint-space metric, both epipolar directions and the Sampson distance to the
H-variety are the same for (x1, x2, H) and (x2, x1, H^-1) to first order. Whitening r by
C^-1/2 sigma = I - c u u^T with c = 1 - 1 / sqrt(1 + tau^2 / sigma^2) (:func:`relief_whitening`)
leaves the across component at the noise level and scales the along component down.

Estimation (:func:`estimate_relief`, variance components). For a plane's points, the along
components b_i = u_i^T r_i and across components a_i = n_i^T r_i are independent with variances
s^2 + tau^2 and s^2 (s the plane's noise level). At a fitted model the plane's own parameters v_k
(3 of them: changing v_k moves H x1 along its epipolar line) absorb 3 along components, so under a
flat plane (tau = 0) (sum b^2 / (n - 3)) / (sum a^2 / n) follows the F(n - 3, n) distribution (to
first order, for Gaussian noise; F's parameters are shared by all points and take a negligible
share of one plane's across components). tau_k is kept at 0 unless that ratio exceeds the F
quantile at ``level`` (a flat plane is called flat with probability ``level``); otherwise
tau^2 = sum b^2 / (n - 3) - sum a^2 / n and s^2 = sum a^2 / n (the method of moments). Gross errors
(a wrong match labelled on the plane, a corner that slid along an edge) are left out first: points
whose (a / s_a)^2 + (b / s_b)^2 exceeds the chi2_2 bound at ``TRIM_LEVEL`` (0.99), s_a and s_b the
robust scales 1.4826 median |a| and 1.4826 median |b|; both components lose the same share of their
variance to the trim (divided out), so the test and the estimate stay as they were for Gaussian
noise. The trim matters on real data: on the Oxford Corridor the along components are heavy-tailed
(kurtosis 23 over all its planes) while their bulk shows no relief (robust scale ratio along /
across 0.93); on Wadham and Merton II the bulk itself is wider along (ratio 2.1). Using
the across scale s of the data (not the sigma passed by the user) makes the test and the ratio
tau / s independent of a misstated sigma. For the planes of one view pair
(:func:`estimate_reliefs`, what ``fhgraph.estimate`` uses) s^2 is pooled over all their across
components, and each plane's along variance is tested against it: F(n_k - 3, sum_k n_k).
"""

from __future__ import annotations

import math

import numpy as np

from .fdist import f_quantile
from .sampson import HomographyTerm

__all__ = ["relief_directions", "plane_relief_parts", "relief_components", "relief_whitening",
           "whitening_strength", "estimate_relief", "estimate_reliefs", "ReliefEstimate"]

#: the gross-error trim keeps the points within the chi2_2 bound at this level (the level of fhgraph's label
#: verification), each component by its own robust scale
TRIM_LEVEL = 0.99
_TRIM = -2.0 * math.log(1.0 - TRIM_LEVEL)
#: E[z_1^2] of a 2D standard normal z truncated to |z|^2 <= _TRIM (chi2_2 is exponential with mean 2): what
#: the trim leaves of each component's variance
_KEPT_VARIANCE = 1.0 - 0.5 * _TRIM * (1.0 - TRIM_LEVEL) / TRIM_LEVEL


def relief_directions(F: np.ndarray, H: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """(N, 2) unit relief directions u_i in the residual plane of the homography Sampson error (15)
    of H at the (N, 2) matches x1, x2 (any one frame, F and H in that frame); see the module
    docstring. The sign of u_i is arbitrary."""
    n = len(x1)
    X1 = np.column_stack([x1, np.ones(n)])
    X2 = np.column_stack([x2, np.ones(n)])
    P, Q, h3, sa, ba, sd = HomographyTerm(x1, x2, precompute=False).whitening_parts(np.asarray(H, dtype=float))
    return _directions(F, X1, X2, P, Q, h3, sa, ba, sd)


def plane_relief_parts(F: np.ndarray, H: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The homography residual rows r of (15) (2, N) and the relief directions u (N, 2) of (N, 2)
    matches x1, x2 each under its own homography H (N, 3, 3) (the planes of a pair at once; any one
    frame, F and H in it): :meth:`HomographyTerm.residuals` and :func:`relief_directions` in one pass."""
    n = len(x1)
    X1 = np.column_stack([x1, np.ones(n)])
    u2, v2 = x2[:, 0], x2[:, 1]
    h = np.einsum("nij,nj->in", H, X1)
    e1, e2 = v2 * h[2] - h[1], h[0] - u2 * h[2]
    P = (v2[:, None] * H[:, 2, :2] - H[:, 1, :2]).T  # d e1 / d x1
    Q = (H[:, 0, :2] - u2[:, None] * H[:, 2, :2]).T  # d e2 / d x1
    h3 = h[2]
    a = P[0] ** 2 + P[1] ** 2 + h3 * h3
    c = Q[0] ** 2 + Q[1] ** 2 + h3 * h3
    b = P[0] * Q[0] + P[1] * Q[1]
    ba = b / a
    sa, sd = np.sqrt(a), np.sqrt(c - b * ba)
    r = np.array([e1 / sa, (e2 - ba * e1) / sd])
    return r, _directions(F, X1, np.column_stack([x2, np.ones(n)]), P, Q, h3, sa, ba, sd)


def _directions(F, X1, X2, P, Q, h3, sa, ba, sd):
    def unit_dirs(lines):
        d = np.column_stack([lines[:, 1], -lines[:, 0]])
        return d / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-300)[:, None]

    d1 = unit_dirs(X2 @ F)  # along l1 = F^T x2 in view 1
    d2 = unit_dirs(X1 @ F.T)  # along l2 = F x1 in view 2
    out = []
    for g0, g1 in ((P[0] * d1[:, 0] + P[1] * d1[:, 1], Q[0] * d1[:, 0] + Q[1] * d1[:, 1]),  # J (d1, 0)
                   (h3 * d2[:, 1], -h3 * d2[:, 0])):  # J (0, d2)
        out.append(np.column_stack([g0 / sa, (g1 - ba * g0) / sd]))  # L^-1 J D
    S = out[0][:, :, None] * out[0][:, None, :] + out[1][:, :, None] * out[1][:, None, :]
    # dominant eigenvector of the 2x2 S = [[s00, s01], [s01, s11]]
    theta = 0.5 * np.arctan2(2.0 * S[:, 0, 1], S[:, 0, 0] - S[:, 1, 1])
    return np.column_stack([np.cos(theta), np.sin(theta)])


def relief_components(r: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(along b (N,), across a (N,)) of (2, N) residual rows r for (N, 2) relief directions u."""
    b = u[:, 0] * r[0] + u[:, 1] * r[1]
    a = u[:, 0] * r[1] - u[:, 1] * r[0]
    return b, a


def whitening_strength(ratio2: float) -> float:
    """c = 1 - 1 / sqrt(1 + ratio2) of :func:`relief_whitening` (0: no relief, -> 1 as tau -> infinity):
    the along component of a residual is scaled by 1 - c."""
    return 1.0 - 1.0 / math.sqrt(1.0 + float(ratio2))


def relief_whitening(u: np.ndarray, ratio2: float) -> np.ndarray:
    """(N, 2, 2) matrices I - c u_i u_i^T, c = :func:`whitening_strength` (ratio2), ratio2 = tau^2 /
    sigma^2: sigma C_i^-1/2 for C_i = sigma^2 I + tau^2 u_i u_i^T (applied to the residual rows r_i)."""
    c = whitening_strength(ratio2)
    return np.eye(2)[None] - c * (u[:, :, None] * u[:, None, :])


class ReliefEstimate:
    """The outcome of :func:`estimate_relief` for one plane (units of the residuals given).

    tau2: the relief variance (0 when not significant); s2: the plane's noise variance (sum of the
    squared across components of the kept points over n); ratio2 = tau2 / s2; statistic:
    (sum b^2 / (n - fitted)) / (sum a^2 / n); threshold: the F(n - fitted, n) quantile it was compared
    with; kept: n, the points that entered (after the gross-error trim); sum_b2, sum_a2, dof_b: the
    trimmed, truncation-corrected sums and n - fitted (for pooling across planes)."""

    __slots__ = ("tau2", "s2", "statistic", "threshold", "kept", "sum_b2", "sum_a2", "dof_b", "excess2")

    def __init__(self, tau2, s2, statistic, threshold, kept, sum_b2=0.0, sum_a2=0.0, dof_b=0, excess2=0.0):
        self.tau2, self.s2, self.statistic, self.threshold, self.kept = tau2, s2, statistic, threshold, kept
        self.sum_b2, self.sum_a2, self.dof_b = sum_b2, sum_a2, dof_b  # trimmed, truncation-corrected sums
        self.excess2 = excess2  # the along variance beyond the noise whether or not the test passed (>= 0)

    @property
    def ratio2(self) -> float:
        return self.tau2 / self.s2 if self.s2 > 0 else 0.0

    def __repr__(self):
        return (f"ReliefEstimate(tau2={self.tau2:.4g}, s2={self.s2:.4g}, statistic={self.statistic:.4g}, "
                f"threshold={self.threshold:.4g}, kept={self.kept})")


def _median_abs(x: np.ndarray) -> float:
    """np.median(np.abs(x)) (the same value) without its overhead on small arrays."""
    n = len(x)
    if n == 0:
        return float("nan")
    y = np.sort(np.abs(x))
    m = n // 2
    return float(y[m]) if n % 2 else float(0.5 * (y[m - 1] + y[m]))


def estimate_relief(r: np.ndarray, u: np.ndarray, level: float = 0.99, fitted: int = 3) -> ReliefEstimate:
    """Variance components of one plane's (2, N) residual rows r with (N, 2) relief directions u
    at a fitted model (see the module docstring): with n points kept after the gross-error trim and
    ``fitted`` parameters of the plane acting along the relief directions (v_k of the joint models:
    3; it moves H x1 along its epipolar line, so it absorbs that many along components), tau^2 > 0
    only when (sum b^2 / (n - fitted)) / (sum a^2 / n) exceeds the F(n - fitted, n) quantile at
    ``level``; then tau^2 = sum b^2 / (n - fitted) - sum a^2 / n."""
    b, a = relief_components(r, u)
    s_a = 1.4826 * _median_abs(a)
    s_b = 1.4826 * _median_abs(b)
    tiny = 1e-300
    keep = (a / max(s_a, tiny)) ** 2 + (b / max(s_b, tiny)) ** 2 <= _TRIM
    n = int(keep.sum())
    if n - fitted < 1:
        return ReliefEstimate(0.0, float(np.mean(a * a)) if len(a) else 0.0, 1.0, np.inf, n)
    sa2 = float(np.sum(a[keep] ** 2)) / n / _KEPT_VARIANCE
    sb2 = float(np.sum(b[keep] ** 2)) / (n - fitted) / _KEPT_VARIANCE
    stat = sb2 / sa2 if sa2 > 0 else np.inf
    thr = f_quantile(level, n - fitted, n)
    tau2 = sb2 - sa2 if stat > thr else 0.0
    return ReliefEstimate(tau2, sa2, stat, thr, n, sb2 * (n - fitted), sa2 * n, n - fitted, max(0.0, sb2 - sa2))


def estimate_reliefs(rs: list, us: list, level: float = 0.99, fitted: int = 3) -> list:
    """:func:`estimate_relief` for the planes of one view pair, against the pair's pooled noise level,
    each plane's along / across variance ratio shrunk toward the pair's pooled ratio (empirical Bayes).

    Pooled noise. The planes of one pair share the cameras and the corner detector, so their across
    components (noise only, whatever the relief) estimate one noise variance s^2 = sum_k sum a^2 /
    sum_k n_k (each plane trimmed and truncation-corrected as in :func:`estimate_relief`). Each plane's
    test compares its own along variance with it: (sum b^2 / (n_k - 3)) / s^2 follows F(n_k - 3,
    sum_k n_k) under a flat plane, so a flat plane is still called flat with probability ``level``, but
    a small plane's test no longer hangs on its own few across components (8 points whose across
    components happen to be small made a flat-looking plane "rough" at 3x the pooled scale).

    Shrinkage. A small plane's ratio lambda_k = (s^2 + tau_k^2) / s^2 is noisy (log lambda_k has
    variance about 2 / (n_k - 3)); the planes of one pair usually share the construction of the scene,
    so with log lambda_k ~ N(mu, omega^2) across planes (mu the log of the pooled ratio, omega^2 by the
    method of moments) each plane's log lambda_k is replaced by its posterior mean. A plane keeps
    tau_k = 0 unless its own test calls it not flat, so a flat plane stays flat with probability
    ``level`` whatever the other planes do; otherwise tau_k^2 = s^2 (lambda_k - 1) with the shrunk
    lambda_k (0 if that is below 1). Every plane's ``excess2`` is that shrunk value whether or not
    its test passed (the covariance of a plane fitted as flat adds it). With one plane this is
    :func:`estimate_relief` (``excess2`` the unshrunk moment estimate, 0 if negative)."""
    ests = [estimate_relief(r, u, level, fitted) for r, u in zip(rs, us)]
    ok = [e for e in ests if e.dof_b > 0 and e.sum_a2 > 0]
    if len(ok) < 2:
        return ests
    n_a = sum(e.kept for e in ok)
    s2 = sum(e.sum_a2 for e in ok) / n_a
    for e in ok:
        e.s2, e.statistic = s2, e.sum_b2 / e.dof_b / s2
        e.threshold = f_quantile(level, e.dof_b, n_a)
        e.tau2 = e.sum_b2 / e.dof_b - s2 if e.statistic > e.threshold else 0.0
    lam = np.array([e.statistic for e in ok])
    v = np.array([2.0 / e.dof_b + 2.0 / n_a for e in ok])
    mu = math.log(sum(e.sum_b2 for e in ok) / sum(e.dof_b for e in ok) / s2)
    omega2 = max(0.0, float(np.mean((np.log(np.maximum(lam, 1e-300)) - mu) ** 2 - v)))
    for e in ok:
        lk, vk = math.log(max(e.statistic, 1e-300)), 2.0 / e.dof_b + 2.0 / n_a
        post = mu if omega2 == 0 else (lk / vk + mu / omega2) / (1.0 / vk + 1.0 / omega2)
        e.excess2 = max(0.0, s2 * (math.exp(post) - 1.0))  # shrunk, for every plane (the covariance uses it)
        if e.tau2 > 0:
            e.tau2 = e.excess2
    return ests
