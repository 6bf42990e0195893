"""Plane detection from two-view matches and verification of plane labels.

* :func:`detect_planes` - labels (N,) from point matches alone: a robust F, then sequential RANSAC
  for homographies *compatible with F* (3-point minimal samples, H&Z Result 13.6), locally optimized
  (LO-RANSAC), accepted only when significant (a-contrario test), and a final assignment of every
  point to the plane that explains it best.
* :func:`verify_labels` - given labels, keep on each plane only the points that its homography
  explains (Sampson error (15) below a chi-square bound), refitting until nothing changes.
* :func:`compatible_homography` - H = A - e2 v^T compatible with F from >= 3 matches.
* :func:`inlier_thresholds` - the two chi-square bounds below.

Thresholds follow from the noise level sigma (pixels, isotropic, per coordinate, both images) and a
probability ``level``: for a correct model, (14) / sigma^2 is chi-square with 1 degree of freedom and
(15) / sigma^2 chi-square with 2, to first order (H&Z Sec. 4.7.1, 11.4.3). So a point is an inlier of

* F when its Sampson error (14) is below t_F = sigma^2 chi2_1(level) (6.63 sigma^2 at level 0.99),
* H when its Sampson error (15) is below t_H = sigma^2 chi2_2(level) = -2 ln(1 - level) sigma^2
  (9.21 sigma^2 at level 0.99),

and a true inlier is rejected with probability 1 - level. This module is the robust front end: it
calls OpenCV (USAC) for the initial F only; everything else is numpy (and fhgraph's estimators).
"""

from __future__ import annotations

import math
import numbers
import statistics
from dataclasses import dataclass

import numpy as np

from ._checks import check_int as _check_int
from . import _checks as chk
from .geometry import (
    common_scale_transforms,
    dlt_homography,
    homography_residuals,
    left_null_vector,
    normalize_matrix,
    sampson_F,
    sampson_H,
    skew,
    to_homogeneous,
)
from .options import as_options

__all__ = [
    "PlaneDetectionOptions",
    "compatible_homography",
    "detect_planes",
    "inlier_thresholds",
    "verify_labels",
]

F_METHODS = ("magsac", "accurate")
REFITS = ("compatible", "dlt")


@dataclass(frozen=True)
class PlaneDetectionOptions:
    """Settings of :func:`detect_planes`.

    Attributes:
        max_iterations: most minimal samples drawn for one plane (the adaptive bound
            log(1 - confidence) / log(1 - w^s), w the inlier ratio of the best plane so far and s the
            sample size, usually stops much earlier).
        batch_size: minimal samples scored together (one vectorized block).
        refinement_rounds: most refit-and-recount rounds of the local optimization of a plane (refit
            on the inliers, inliers recounted, until the inlier set is a fixed point), and most
            assign-and-refit rounds of the final assignment.
        compatible: draw 3-point homographies compatible with F (H&Z Result 13.6) when an F is given
            or estimated; False: plain 4-point DLT samples (the epipolar outlier test still applies).
        refit: how a plane is refitted to its inliers: "dlt" (the normalized DLT, 8 parameters) or
            "compatible" (H = A - e2 v^T, the 3 parameters v fitted by Gauss-Newton on the Sampson
            errors (15) with F held fixed; only with an F and ``compatible``). Compatible refits
            inherit the errors of the robust F; on AdelaideRMF-H (19 scenes, sigma 1 px, 5 runs) DLT
            refits gave a mean misclassification of 5.3% against 6.8% (energy labelling) and 6.9%
            against 8.0% (nearest-plane labelling). Samples are compatible either way.
        estimate_F: when ``F`` is not given, estimate it robustly (OpenCV USAC, then Sampson
            refinement) to reject points that are outliers of the epipolar geometry and to draw
            compatible samples. False: no F at all (4-point samples, no epipolar outlier test).
        F_method: "accurate" (``cv2.USAC_ACCURATE``: GC-RANSAC local optimization, SPRT; its
            threshold is the bound on the Sampson distance, as here) or "magsac"
            (``cv2.USAC_MAGSAC``, MAGSAC++, which reads the threshold as an upper bound of the noise).
        F_max_iterations: iteration limit passed to OpenCV.
        F_refinement_rounds: rounds of Sampson LM refinement of F (``fhgraph.estimate`` with
            ``method="separate"`` and no planes) on its current inliers, each followed by a recount of
            the inliers; 0 keeps OpenCV's F.
        min_width: a plane's points must span an area: in both views their RMS distance to their
            best-fitting line must exceed ``min_width * sigma`` pixels. A best support that does not is
            a line of points (any plane through it fits); those points are put on no plane.
        max_nfa: significance bound of the a-contrario test (Moisan and Stival 2004): a plane is
            accepted only when its number of false alarms, the expected number of minimal samples
            that would gather as much support by chance, is below this; None: no test (every plane
            with ``min_points`` inliers is accepted).
        assignment: only for ``fhgraph.estimate(labels=None)``: how matches are re-assigned after the
            joint refinement: "energy" (:func:`_energy_assignment`: the energy of the labelling step
            with the jointly refined homographies held fixed), "chi2" (a match goes to the best plane
            whose chi-square test S_H <= sigma^2 chi2_2(level) passes, else to no plane if its epipolar
            test passes, else it is an outlier) or "gric" (Torr's GRIC per match: plane or no plane by
            the smaller of S_H / sigma^2 + 2 ln 4 and S_F / sigma^2 + 3 ln 4; it leaves more
            low-parallax points off the planes). Measured on 4 synthetic scenes (3 planes of 60, 60
            off, 30% outliers, sigma 1): misclassification 11.4% (energy), 12.5% (chi2), 22.7% (gric);
            F error (18) over that of the estimate from the true labels 1.05, 1.07, 1.09. On
            AdelaideRMF-H (sigma 1 px): 5.3% (energy) against 5.8% (chi2).
        reassignment_rounds: most refine-and-reassign rounds of ``estimate(labels=None)``.
        labelling: the final assignment of matches to the planes found (step 4 of
            :func:`detect_planes`): "energy" (PEARL, see :mod:`fhgraph._labelling`: the Sampson
            errors, a smoothness term between neighbouring matches and a cost per plane, minimized by
            alpha-expansion over the planes found and more candidates from local samples) or
            "nearest" (each match to the plane of least Sampson error below t_H, planes refitted,
            repeated; no spatial term). Measured on AdelaideRMF-H (sigma 1 px, 5 runs): mean
            misclassification 5.3% (energy) against 6.9% (nearest), at about 0.45 s against 0.05 s per
            scene (100-2000 matches). On the Corridor (55 pairs, per-pair detection, sigma 0.5) the
            joint F's mean distance to the calibrated F is 5.79 px against 6.07 px.
        smoothness: lambda of the energy, the cost (in units of S_H / sigma^2) of two matches that
            are close in (x1, x2) taking different labels.
        neighbours: k of the k-nearest-neighbour graph of the smoothness term.
        label_cost: beta of the energy, the cost of one plane (in units of S_H / sigma^2).
        local_samples: candidate homographies drawn from neighbourhoods (3 matches among the
            ``neighbours`` nearest of a random match, compatible with F) for the energy labelling.
    """

    max_iterations: int = 2000
    batch_size: int = 100
    refinement_rounds: int = 10
    compatible: bool = True
    estimate_F: bool = True
    F_method: str = "accurate"
    F_max_iterations: int = 10_000
    F_refinement_rounds: int = 2
    min_width: float = 3.0
    refit: str = "dlt"
    max_nfa: float | None = 1.0
    assignment: str = "energy"
    reassignment_rounds: int = 5
    labelling: str = "energy"
    smoothness: float = 1.0
    neighbours: int = 10
    label_cost: float = 40.0
    local_samples: int = 300

    def __post_init__(self):
        for name, low in (("max_iterations", 1), ("batch_size", 1), ("refinement_rounds", 0),
                          ("F_max_iterations", 1), ("F_refinement_rounds", 0), ("reassignment_rounds", 1)):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, numbers.Integral) or val < low:
                raise ValueError(f"{name}: expected an integer >= {low}, got {val!r}")
        for name in ("compatible", "estimate_F"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"{name}: expected True or False, got {getattr(self, name)!r}")
        chk.check_choice(self.F_method, "F_method", F_METHODS)
        chk.check_choice(self.refit, "refit", REFITS)
        chk.check_choice(self.assignment, "assignment", ("energy", "chi2", "gric"))
        chk.check_choice(self.labelling, "labelling", ("energy", "nearest"))
        for name in ("smoothness", "label_cost"):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, numbers.Real) or not (np.isfinite(val) and val >= 0):
                raise ValueError(f"{name}: expected a finite number >= 0, got {val!r}")
        for name, low in (("neighbours", 1), ("local_samples", 0)):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, numbers.Integral) or val < low:
                raise ValueError(f"{name}: expected an integer >= {low}, got {val!r}")
        w = self.min_width
        if isinstance(w, bool) or not isinstance(w, numbers.Real) or not (np.isfinite(w) and w >= 0):
            raise ValueError(f"min_width: expected a finite number >= 0 (units of sigma), got {w!r}")
        a = self.max_nfa
        if a is not None and (isinstance(a, bool) or not isinstance(a, numbers.Real) or not a > 0):
            raise ValueError(f"max_nfa: expected a number > 0 or None, got {a!r}")


# -- thresholds ------------------------------------------------------------------------------------

def _check_probability(p, name: str) -> float:
    if isinstance(p, bool) or not isinstance(p, numbers.Real):
        raise TypeError(f"{name}: expected a probability in (0, 1), got {type(p).__name__}")
    p = float(p)
    if not 0.0 < p < 1.0:
        raise ValueError(f"{name}: expected a probability in (0, 1), got {p!r}")
    return p


def inlier_thresholds(sigma=1.0, level=0.99) -> tuple[float, float]:
    """Inlier bounds (pixels^2) on the Sampson errors (14) of F and (15) of H.

    Args:
        sigma: noise standard deviation in pixels (per coordinate, both images), > 0.
        level: probability that a true inlier passes, in (0, 1).

    Returns:
        (t_F, t_H) = (sigma^2 chi2_1(level), sigma^2 chi2_2(level)), with the quantiles
        chi2_1(p) = Phi^{-1}((1 + p) / 2)^2 and chi2_2(p) = -2 ln(1 - p).
    """
    sigma = chk.check_sigma(sigma)
    level = _check_probability(level, "level")
    chi2_1 = statistics.NormalDist().inv_cdf(0.5 * (1.0 + level)) ** 2
    chi2_2 = -2.0 * math.log1p(-level)
    return sigma**2 * chi2_1, sigma**2 * chi2_2


# -- compatible homographies (H&Z Result 13.6) -------------------------------------------------------

def _compatible_batch(A: np.ndarray, e2: np.ndarray, X1: np.ndarray, X2: np.ndarray):
    """Compatible H (K, 3, 3) from K triples of homogeneous points X1, X2 (K, 3, 3), and validity (K,).

    Each match gives x2 x (A x1) = (v^T x1)(x2 x e2), so v^T x1 = b with b as in Result 13.6. A
    triple is invalid when its view-1 points are collinear (M singular) or a view-2 point is at the
    epipole (no constraint).
    """
    c = np.cross(X2, X1 @ A.T)
    d = np.cross(X2, e2)
    dd = np.einsum("kij,kij->ki", d, d)
    scale = np.einsum("kij,kij->ki", X2, X2) * float(e2 @ e2)
    ok = np.all(dd > 1e-12 * scale, axis=1)
    b = np.einsum("kij,kij->ki", c, d) / np.where(dd > 0, dd, 1.0)
    det = np.linalg.det(X1)
    ok &= np.abs(det) > 1e-12 * np.prod(np.linalg.norm(X1, axis=2), axis=1)
    M = np.where(ok[:, None, None], X1, np.eye(3))
    v = np.linalg.solve(M, b[:, :, None])[:, :, 0]
    H = A[None] - e2[None, :, None] * v[:, None, :]
    return H, ok


def _compatible_fit(A: np.ndarray, e2: np.ndarray, X1: np.ndarray, x2: np.ndarray, steps: int = 3):
    """H = A - e2 v^T (3, 3) fitted to n >= 3 matches: algebraic v, then Gauss-Newton on (15) over v.

    X1 (n, 3) homogeneous, x2 (n, 2), one frame. The Gauss-Newton steps minimize the sum of Sampson
    errors (15) over the 3 parameters v (Jacobian: that of :func:`homography_residuals` with
    respect to vec(H) times d vec(H) / d v = -e2 (x) I); a step is kept only when it lowers the cost.
    Returns None when the matches do not determine v.
    """
    X2 = np.column_stack([x2, np.ones(len(x2))])
    c = np.cross(X2, X1 @ A.T)
    d = np.cross(X2, e2)
    dd = np.einsum("ij,ij->i", d, d)
    use = dd > 1e-12 * np.einsum("ij,ij->i", X2, X2) * float(e2 @ e2)
    if use.sum() < 3:
        return None
    M = X1[use] * np.sqrt(dd[use])[:, None]
    rhs = np.einsum("ij,ij->i", c[use], d[use]) / np.sqrt(dd[use])
    sv = np.linalg.svd(M, compute_uv=False)
    if sv[2] <= 1e-10 * sv[0]:
        return None
    v = np.linalg.lstsq(M, rhs, rcond=None)[0]
    x1 = X1[:, :2] / X1[:, 2:3]
    H = A - np.outer(e2, v)
    r, J = homography_residuals(H, x1, x2, jacobian=True)
    cost = float(np.sum(r * r))
    for _ in range(steps):
        Jv = -np.einsum("nmab,a->nmb", J.reshape(len(x1), 2, 3, 3), e2).reshape(-1, 3)
        dv = np.linalg.lstsq(Jv, -r.ravel(), rcond=None)[0]
        H_new = A - np.outer(e2, v + dv)
        r_new, J_new = homography_residuals(H_new, x1, x2, jacobian=True)
        c_new = float(np.sum(r_new * r_new))
        if not np.isfinite(c_new) or c_new >= cost:
            break
        v, H, r, J, done, cost = v + dv, H_new, r_new, J_new, c_new > (1.0 - 1e-6) * cost, c_new
        if done:
            break
    return H


def compatible_homography(F, x1, x2) -> np.ndarray:
    """The homography compatible with F through >= 3 matches (H&Z Result 13.6).

    With A = [e2]_x F, every H = A - e2 v^T is compatible with F (H^T F skew-symmetric, eq. 1), and
    each match gives one linear equation v^T x1_i = b_i, b_i = (x2_i x (A x1_i))^T (x2_i x e2) /
    ||x2_i x e2||^2. Three matches whose view-1 points are not collinear determine v; with more, v is
    the least-squares solution of these equations weighted by ||x2_i x e2|| (the algebraic error
    x2 x (H x1), not a geometric one), in a common-scale normalized frame.

    Args:
        F: (3, 3) fundamental matrix, x2^T F x1 = 0, pixels.
        x1, x2: (N, 2) pixel coordinates in views 1 and 2, N >= 3, consistent with F (each x2_i on the
            epipolar line F x1_i); the part of x2_i along its epipolar line is what fixes v.

    Returns:
        H: (3, 3), x2 ~ H x1 in pixels, unit Frobenius norm, entry of largest magnitude positive.

    Raises:
        ValueError: fewer than 3 matches; :class:`fhgraph.DegenerateError` when the view-1 points are
        collinear or every view-2 point lies at the epipole.
    """
    from .errors import DegenerateError

    F = chk.check_matrix3(F, "F")
    x1, x2 = chk.check_pair(x1, x2)
    if len(x1) < 3:
        raise ValueError(f"x1, x2: a compatible homography needs at least 3 matches, got {len(x1)}")
    T1, T2, _ = common_scale_transforms(x1, x2)
    X1 = to_homogeneous(x1) @ T1.T
    x2n = (to_homogeneous(x2) @ T2.T)[:, :2]
    Fn = np.linalg.inv(T2).T @ F @ np.linalg.inv(T1)
    Fn /= np.linalg.norm(Fn)
    e2 = left_null_vector(Fn)
    Hn = _compatible_fit(skew(e2) @ Fn, e2, X1, x2n, steps=0)
    if Hn is None:
        raise DegenerateError("x1, x2: the compatible homography is not determined: the view-1 points are "
                              "collinear, or fewer than 3 view-2 points lie away from the epipole")
    return normalize_matrix(np.linalg.solve(T2, Hn @ T1))


# -- batched scoring ------------------------------------------------------------------------------

def _sampson_H_batch(H: np.ndarray, X1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Sampson errors (15) (K, n) of K homographies (K, 3, 3) at n matches (X1 (n, 3), x2 (n, 2)).

    The same quantity as :func:`fhgraph.geometry.sampson_H`: e^T (J J^T)^{-1} e with e the first
    two rows of [x2]_x H x1 and J its derivative with respect to (x1, y1, x2, y2) (H&Z eq. 4.13).
    """
    h = np.einsum("kij,nj->kni", H, X1)
    u, v = x2[:, 0], x2[:, 1]
    e1 = v * h[..., 2] - h[..., 1]
    e2 = h[..., 0] - u * h[..., 2]
    p1 = v * H[:, 2, 0, None] - H[:, 1, 0, None]
    p2 = v * H[:, 2, 1, None] - H[:, 1, 1, None]
    q1 = H[:, 0, 0, None] - u * H[:, 2, 0, None]
    q2 = H[:, 0, 1, None] - u * H[:, 2, 1, None]
    h3 = h[..., 2]
    a = p1 * p1 + p2 * p2 + h3 * h3
    b = p1 * q1 + p2 * q2
    c = q1 * q1 + q2 * q2 + h3 * h3
    with np.errstate(divide="ignore", invalid="ignore"):
        err = (c * e1 * e1 - 2.0 * b * e1 * e2 + a * e2 * e2) / (a * c - b * b)
    return np.where(np.isfinite(err) & (err >= 0), err, np.inf)


def _dlt4_batch(X1: np.ndarray, X2: np.ndarray):
    """Homographies (K, 3, 3) through K quadruples of homogeneous points (K, 4, 3), and validity (K,).

    Invalid when three of the four points are collinear in either view.
    """
    K = len(X1)
    z = np.zeros((K, 4, 3))
    u, v, w = X2[..., 0:1], X2[..., 1:2], X2[..., 2:3]
    r1 = np.concatenate([z, -w * X1, v * X1], axis=2)
    r2 = np.concatenate([w * X1, z, -u * X1], axis=2)
    M = np.concatenate([r1, r2], axis=1)  # (K, 8, 9)
    _, _, Vt = np.linalg.svd(M)
    H = Vt[:, -1].reshape(K, 3, 3)
    ok = np.ones(K, bool)
    for X in (X1, X2):
        n = np.prod(np.linalg.norm(X, axis=2), axis=1) ** 0.75
        for tri in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)):
            ok &= np.abs(np.linalg.det(X[:, tri])) > 1e-9 * n
    return H, ok


def _distinct_samples(gen: np.random.Generator, n: int, s: int, k: int) -> np.ndarray:
    """(k, s) rows of s distinct indices in [0, n), each row uniform among such sets."""
    return np.argsort(gen.random((k, n)), axis=1)[:, :s] if n <= 64 else _distinct_large(gen, n, s, k)


def _distinct_large(gen, n, s, k):
    idx = gen.integers(0, n, size=(k, s))
    while True:
        srt = np.sort(idx, axis=1)
        dup = np.any(srt[:, 1:] == srt[:, :-1], axis=1)
        if not dup.any():
            return idx
        idx[dup] = gen.integers(0, n, size=(int(dup.sum()), s))


def _spread(x: np.ndarray) -> float:
    """RMS distance (same units as x) of (n, 2) points to their best-fitting line."""
    if len(x) < 3:
        return 0.0
    sv = np.linalg.svd(x - x.mean(axis=0), compute_uv=False)
    return float(sv[1] / np.sqrt(len(x)))


# -- robust F ----------------------------------------------------------------------------------------

def _robust_F(x1, x2, t_F, confidence, opts: PlaneDetectionOptions):
    """F (3, 3) in pixels from OpenCV USAC plus Sampson refinement on its inliers, or None."""
    import cv2

    from .api import estimate

    method = cv2.USAC_MAGSAC if opts.F_method == "magsac" else cv2.USAC_ACCURATE
    try:
        F, _ = cv2.findFundamentalMat(x1.astype(np.float64), x2.astype(np.float64), method,
                                      float(np.sqrt(t_F)), float(confidence), int(opts.F_max_iterations))
    except cv2.error:
        return None
    if F is None or F.shape != (3, 3) or not np.all(np.isfinite(F)):
        return None
    F = normalize_matrix(F)
    inl = sampson_F(F, x1, x2) < t_F
    for _ in range(opts.F_refinement_rounds):
        if inl.sum() < 8:
            break
        try:
            F_new = estimate(x1[inl], x2[inl], np.full(int(inl.sum()), -1), method="separate").F
        except ValueError:  # DegenerateError included: keep the current F
            break
        new = sampson_F(F_new, x1, x2) < t_F
        if new.sum() < inl.sum():
            break
        F, stop, inl = F_new, np.array_equal(new, inl), new
        if stop:
            break
    return F if inl.sum() >= 8 else None


# -- one plane ---------------------------------------------------------------------------------------

def _fit_plane(X1, x2, A, e2, refit):
    """Refit of a plane's H to its matches: compatible with F (A, e2 given, refit "compatible") or DLT."""
    if A is not None and refit == "compatible":
        return _compatible_fit(A, e2, X1, x2)
    return dlt_homography(X1[:, :2], x2)


class _PlaneSearch:
    """RANSAC for one plane among n matches in a common-scale normalized frame."""

    def __init__(self, X1, x2, t, Fn, opts, confidence, gen):
        self.X1, self.x2, self.t = X1, x2, t
        self.opts, self.confidence, self.gen = opts, confidence, gen
        self.compatible = Fn is not None and opts.compatible
        self.A = self.e2 = None
        if self.compatible:
            self.e2 = left_null_vector(Fn)
            self.A = skew(self.e2) @ Fn
        self.X2 = np.column_stack([x2, np.ones(len(x2))])
        self.one_dimensional = Fn is not None

    def hypotheses(self, idx: np.ndarray):
        if self.compatible:
            return _compatible_batch(self.A, self.e2, self.X1[idx], self.X2[idx])
        return _dlt4_batch(self.X1[idx], self.X2[idx])

    def fit(self, inl: np.ndarray):
        """Homography refitted to the matches ``inl`` (compatible with F or free), or None."""
        return _fit_plane(self.X1[inl], self.x2[inl], self.A, self.e2, self.opts.refit)

    def refine(self, H: np.ndarray):
        """Refit on the inliers to a fixed point: (H, inlier mask, MSAC cost)."""
        err = _sampson_H_batch(H[None], self.X1, self.x2)[0]
        inl = err < self.t
        for _ in range(self.opts.refinement_rounds):
            if inl.sum() < 4:
                break
            H_new = self.fit(inl)
            if H_new is None:
                break
            err_new = _sampson_H_batch(H_new[None], self.X1, self.x2)[0]
            new = err_new < self.t
            if np.minimum(err_new, self.t).sum() > np.minimum(err, self.t).sum():
                break
            H, err, same, inl = H_new, err_new, np.array_equal(new, inl), new
            if same:
                break
        return H, inl, float(np.minimum(err, self.t).sum())

    def run(self):
        n = len(self.X1)
        s = 3 if self.compatible else 4
        if n < s:
            return None, np.zeros(n, bool)
        best = (None, np.zeros(n, bool), np.inf)
        drawn, needed = 0, self.opts.max_iterations
        log_fail = math.log(1.0 - self.confidence)
        while drawn < min(needed, self.opts.max_iterations):
            k = min(self.opts.batch_size, self.opts.max_iterations - drawn)
            drawn += k
            H, ok = self.hypotheses(_distinct_samples(self.gen, n, s, k))
            if not ok.any():
                continue
            err = _sampson_H_batch(H[ok], self.X1, self.x2)
            cost = np.minimum(err, self.t).sum(axis=1)
            j = int(np.argmin(cost))
            if cost[j] < best[2]:
                # LO-RANSAC: every new best sample is refined at once
                cand = self.refine(H[ok][j])
                if cost[j] < cand[2]:
                    cand = (H[ok][j], err[j] < self.t, float(cost[j]))
                if cand[2] < best[2]:
                    best = cand
                    w = best[1].sum() / n
                    p = w**s
                    needed = 0 if p >= 1.0 else (math.inf if p <= 0.0 else log_fail / math.log1p(-p))
        return best[0], best[1]


def _log10_binomial_tail(n: int, k: int, p: float) -> float:
    """log10 P[X >= k] for X ~ Binomial(n, p)."""
    if k <= 0:
        return 0.0
    if k > n:
        return -math.inf
    i = np.arange(k, n + 1)
    lg = np.vectorize(math.lgamma)
    logpmf = (math.lgamma(n + 1) - lg(i + 1) - lg(n - i + 1) + i * math.log(p) + (n - i) * math.log1p(-p))
    top = logpmf.max()
    return float((top + np.log(np.exp(logpmf - top).sum())) / math.log(10.0))


#: the chance density is measured in the band of Sampson distances [sqrt(t), _BAND sqrt(t))
_BAND = 5.0


def _log10_nfa(search: "_PlaneSearch", H: np.ndarray, inl: np.ndarray) -> float:
    """log10 of the number of false alarms of a plane with the inliers ``inl`` among the pool.

    A-contrario test (Moisan and Stival, IJCV 2004, "ORSA"): under the chance model the pool's
    points fall at Sampson distances from H with a smooth density, so the probability p of falling
    within sqrt(t) is estimated from the points at distances in [sqrt(t), B sqrt(t)), B = 5: p = (their
    number + 1) / ((B - 1) (n - k)) when the errors are one-dimensional (points on their epipolar
    lines, a compatible H: distance along the line), (B^2 - 1) instead of B - 1 when two-dimensional
    (no F). NFA = C(n, s) P[Binomial(n - s, p) >= k - s], s the sample size: the expected number of
    minimal samples among the n points that would get at least as much support by chance.
    """
    n, k = len(inl), int(inl.sum())
    s = 3 if search.compatible else 4
    err = _sampson_H_batch(H[None], search.X1, search.x2)[0]
    band = int(((err >= search.t) & (err < _BAND**2 * search.t)).sum())
    area = (_BAND - 1.0) if search.one_dimensional else (_BAND**2 - 1.0)
    p = min((band + 1.0) / (area * max(n - k, 1)), 0.5)
    log_tests = (math.lgamma(n + 1) - math.lgamma(s + 1) - math.lgamma(n - s + 1)) / math.log(10.0)
    return log_tests + _log10_binomial_tail(n - s, k - s, p)


def _renumber(found: np.ndarray, sizes: list[int]) -> np.ndarray:
    """Labels 0, 1, ... by decreasing plane size (ties in the order found); -1 stays."""
    order = np.argsort(-np.asarray(sizes, dtype=np.int64), kind="stable")
    rank = np.empty(len(sizes), dtype=np.int64)
    rank[order] = np.arange(len(sizes))
    labels = np.full(len(found), -1, dtype=np.int64)
    on = found >= 0
    labels[on] = rank[found[on]]
    return labels


def detect_planes(x1, x2, *, sigma=1.0, F=None, min_points: int = 8, max_planes: int | None = None,
                  confidence: float = 0.999, level: float = 0.99, rng=None, options=None) -> np.ndarray:
    """Find the scene planes seen by two views: one plane label per match.

    1. F: the given one, or (``options.estimate_F``, N >= 8) OpenCV USAC (``USAC_ACCURATE`` by
       default) with the inlier bound sqrt(t_F) pixels, refined by Sampson LM on its inliers. Points
       whose Sampson error (14) is not below t_F = sigma^2 chi2_1(level) are outliers of the epipolar
       geometry and are never put on a plane. Without an F (estimation off, N < 8, or failed) every
       point is a candidate and step 2 uses 4-point samples.
    2. Sequential RANSAC among the candidates not yet on a plane: minimal samples are 3 matches that
       determine the homography compatible with F, H = A - e2 v^T, A = [e2]_x F (H&Z Result 13.6;
       3 degrees of freedom instead of 8, so far fewer samples are needed than with 4-point DLT
       samples, and every hypothesis agrees with the epipolar geometry). Samples are scored by MSAC,
       sum_i min(S_H,i, t_H) with S_H the Sampson error (15) and t_H = sigma^2 chi2_2(level); every
       new best sample is locally optimized (refit on its inliers, see ``options.refit``; recount;
       repeat until the inlier set is a fixed point); sampling stops once ``confidence`` is reached
       for the best plane's inlier ratio.
    3. The best plane is accepted when it has at least ``min_points`` inliers (S_H < t_H) and is
       significant (``options.max_nfa``); its inliers are then removed from the candidates, and
       labelled unless they are (nearly) collinear (``options.min_width``), in which case they are
       put on no plane. The search stops at the first plane not accepted, or after ``max_planes``.
    4. Final assignment (sequential extraction gives points near the meeting line of two planes to
       whichever came first, and can merge neighbouring planes into one): every epipolar inlier goes
       to the plane of least Sampson error (15) if that is below t_H, else to no plane; planes are
       refitted; repeated until nothing changes. Then, with ``options.labelling="energy"`` (the
       default), the labels are refined by minimizing an energy (PEARL, :mod:`fhgraph._labelling`):
       the Sampson errors S_H / sigma^2 of the matches where below chi2_2(level), else 5 chi2_2(level)
       (a plane only takes matches that pass its inlier test; chi2_2(level) for "no plane"), a Potts
       term between neighbouring matches in (x1, x2) (``options.smoothness``, ``options.neighbours``)
       and a cost per plane (``options.label_cost``), by alpha-expansion over the planes found and up
       to 60 more candidates from local samples (``options.local_samples``), refitting the planes
       until the energy stops decreasing. Planes left with fewer than ``min_points`` points, whose
       points are collinear, or that fail the a-contrario test (``options.max_nfa``, a hundred times
       stricter here, as their homographies were fitted to the matches tested), are dropped.

    Args:
        x1, x2: (N, 2) pixel coordinates in views 1 and 2 (row i of one matches row i of the other;
            OpenCV's (N, 1, 2) and float32 accepted).
        sigma: noise standard deviation in pixels, per coordinate, both images, > 0.
        F: optional (3, 3) fundamental matrix in pixels, x2^T F x1 = 0 (any scale).
        min_points: fewest inliers that make a plane, >= 4.
        max_planes: most planes to find, >= 1, or None (no limit).
        confidence: probability, in (0, 1), of drawing at least one all-inlier sample for each
            plane (adaptive RANSAC stopping; also OpenCV's confidence for F).
        level: probability, in (0, 1), that a true inlier passes an inlier test (t_F and t_H above).
        rng: numpy.random.Generator, int seed or None. Same seed, same labels (OpenCV's USAC uses its
            own fixed seed).
        options: :class:`PlaneDetectionOptions` or a dict of its field names.

    Returns:
        labels: (N,) int64, -1 = on no plane (outlier of F, off every plane found, or on a plane with
        fewer than ``min_points`` points), else 0, 1, ... with plane 0 the largest.
    """
    x1, x2 = chk.check_pair(x1, x2)
    sigma = chk.check_sigma(sigma)
    min_points = _check_int(min_points, "min_points", 4)
    if max_planes is not None:
        max_planes = _check_int(max_planes, "max_planes", 1)
    confidence = _check_probability(confidence, "confidence")
    t_F, t_H = inlier_thresholds(sigma, level)
    gen = chk.as_rng(rng)
    opts: PlaneDetectionOptions = as_options(options, PlaneDetectionOptions)
    if F is not None:
        F = normalize_matrix(chk.check_matrix3(F, "F"))
    elif opts.estimate_F and len(x1) >= 8:
        F = _robust_F(x1, x2, t_F, confidence, opts)

    n = len(x1)
    pool = np.ones(n, bool) if F is None else sampson_F(F, x1, x2) < t_F
    T1, T2, s = common_scale_transforms(x1, x2)
    X1 = to_homogeneous(x1) @ T1.T
    x2n = (to_homogeneous(x2) @ T2.T)[:, :2]
    Fn = None
    if F is not None:
        Fn = np.linalg.inv(T2).T @ F @ np.linalg.inv(T1)
        Fn /= np.linalg.norm(Fn)
    width = opts.min_width * sigma
    planes: list[np.ndarray] = []
    F_ok = pool.copy()
    while pool.sum() >= min_points and (max_planes is None or len(planes) < max_planes):
        idx = np.flatnonzero(pool)
        search = _PlaneSearch(X1[idx], x2n[idx], t_H * s * s, Fn, opts, confidence, gen)
        H, inl = search.run()
        if H is None or inl.sum() < min_points:
            break
        if opts.max_nfa is not None and _log10_nfa(search, H, inl) > math.log10(opts.max_nfa):
            break  # the best plane could be a chance alignment: so could every later one
        members = idx[inl]
        pool[members] = False
        if min(_spread(x1[members]), _spread(x2[members])) <= width:
            continue  # a line of points, not a plane: they join no plane
        planes.append(H)
    A = e2 = None
    if Fn is not None and opts.compatible:
        e2 = left_null_vector(Fn)
        A = skew(e2) @ Fn
    def fit(m):
        return _fit_plane(X1[m], x2n[m], A, e2, opts.refit) if m.sum() >= 4 else None

    found = _reassign(planes, X1, x2n, F_ok, t_H * s * s, min_points, width * s, opts.refinement_rounds, fit)
    if opts.labelling == "energy" and F_ok.sum() >= 3:
        found = _energy_labels(found, X1, x2n, np.column_stack([x1, x2]), F_ok, sigma * s, t_H / sigma**2,
                               A, e2, fit, min_points, width * s, max_planes, opts, gen,
                               lambda idx: _PlaneSearch(X1[idx], x2n[idx], t_H * s * s, Fn, opts, confidence, gen))
    return _renumber(found, [int((found == k).sum()) for k in range(int(found.max()) + 1)])


def _energy_data(S: np.ndarray, F_ok: np.ndarray, chi2_2: float) -> np.ndarray:
    """Data costs (K + 1, n) of the energy labelling from S_H / sigma^2 (K, n): a plane only for the
    matches that pass its inlier test and the epipolar test (else 5 chi2_2), chi2_2 for "no plane"."""
    D = np.where((S >= chi2_2) | ~F_ok, 5.0 * chi2_2, S)
    return np.vstack([D, np.full((1, S.shape[1]), chi2_2)])


#: most local candidates kept for the energy labelling (the best by inlier count, distinct inlier sets)
_MAX_LOCAL = 60


def _local_hypotheses(X1, x2n, F_ok, A, e2, Z, gen, m: int, k: int) -> np.ndarray:
    """Up to m homographies (K, 3, 3): each through a random epipolar inlier and 2 of its k nearest
    epipolar inliers in (x1, x2), compatible with F when A, e2 are given (else 4-point DLT)."""
    from scipy.spatial import cKDTree

    idx = np.flatnonzero(F_ok)
    s = 3 if A is not None else 4
    k = min(k, len(idx) - 1)
    if m == 0 or k < s - 1:
        return np.zeros((0, 3, 3))
    _, nb = cKDTree(Z[idx]).query(Z[idx], k + 1)
    seeds = gen.integers(0, len(idx), m)
    pick = np.argsort(gen.random((m, k)), axis=1)[:, :s - 1] + 1  # column 0 is the seed itself
    samples = idx[np.column_stack([seeds, nb[seeds[:, None], pick]])]
    X2 = np.column_stack([x2n, np.ones(len(x2n))])
    H, ok = _compatible_batch(A, e2, X1[samples], X2[samples]) if A is not None else \
        _dlt4_batch(X1[samples], X2[samples])
    return H[ok]


def _energy_labels(found, X1, x2n, Z, F_ok, sigma_n, chi2_2, A, e2, fit, min_points, width, max_planes,
                   opts, gen, search):
    """Step 4 by energy minimization (:mod:`fhgraph._labelling`), from the labels ``found``.

    ``search(idx)`` gives the :class:`_PlaneSearch` of a pool of matches, for the a-contrario test
    that every plane of the result must pass (as in the sequential search: a plane whose support
    could be a chance alignment of points off the planes is dissolved)."""
    from . import _labelling

    t = chi2_2 * sigma_n**2
    Hs, init = [], np.full(len(X1), -1, dtype=np.int64)
    for k in range(int(found.max()) + 1):
        H = fit(found == k)
        if H is not None:
            init[found == k] = len(Hs)
            Hs.append(H)
    # local candidates: those with enough inliers and an inlier set unlike those of better ones, refitted
    loc = _local_hypotheses(X1, x2n, F_ok, A, e2, Z, gen, opts.local_samples, opts.neighbours)
    if len(loc):
        inl = (_sampson_H_batch(loc, X1, x2n) < t) & F_ok
        count = inl.sum(axis=1)
        kept: list[int] = []
        for i in np.argsort(-count, kind="stable"):
            if count[i] < min_points or len(kept) >= _MAX_LOCAL:
                break
            if any((inl[i] & inl[j]).sum() > 0.8 * (inl[i] | inl[j]).sum() for j in kept):
                continue  # nearly the inlier set of a better candidate (Jaccard index)
            kept.append(int(i))
            H = fit(inl[i])
            if H is not None:
                Hs.append(H)
    if not Hs:
        return found

    def data(H_list):
        return _energy_data(_sampson_H_batch(np.stack(H_list), X1, x2n) / sigma_n**2, F_ok, chi2_2)

    ei, ej, w = _labelling.neighbour_graph(Z, opts.neighbours, opts.smoothness)
    labels, Hs = _labelling.minimize(data, fit, Hs, init, ei, ej, w, opts.label_cost, gen)
    # planes too small, lines of points, chance alignments and beyond max_planes (the smallest) join
    # no plane
    ids = [k for k in np.unique(labels[labels >= 0])
           if (labels == k).sum() >= min_points
           and min(_spread(X1[labels == k, :2]), _spread(x2n[labels == k])) > width]
    ids.sort(key=lambda k: -int((labels == k).sum()))
    if opts.max_nfa is not None:
        # the homographies here are fitted to the very matches tested, which favours them: the bound
        # is a hundred times stricter than that of the sequential search (measured on synthetic scenes
        # with points off the planes: chance planes of 12 such points otherwise pass)
        limit = math.log10(opts.max_nfa) - 2.0
        kept = []
        for k in ids:
            idx = np.flatnonzero(F_ok & ((labels == k) | (labels < 0)))
            pool = search(idx)
            # tested with the homography compatible with F through the plane's matches (3 parameters;
            # a DLT refit, 8 parameters, fits a handful of points off the planes too well to tell)
            H = _compatible_fit(A, e2, X1[labels == k], x2n[labels == k]) if A is not None else None
            H = Hs[k] if H is None else H
            inl = _sampson_H_batch(H[None], pool.X1, pool.x2)[0] < pool.t
            if _log10_nfa(pool, H, inl) <= limit:
                kept.append(k)
            else:
                labels[labels == k] = -1
        ids = kept
    if max_planes is not None:
        ids = ids[:max_planes]
    out = np.full(len(X1), -1, dtype=np.int64)
    for n, k in enumerate(ids):
        out[labels == k] = n
    return out


def _energy_assignment(x1, x2, F, H: dict, labels, *, sigma=1.0, level=0.99, options=None, rng=None) -> np.ndarray:
    """Labels of all matches for given F and plane homographies, by the energy of :mod:`fhgraph._labelling`.

    Used by ``fhgraph.estimate(labels=None)`` after the joint refinement: the homographies stay fixed
    (no refits, no new candidates); each match takes a plane, or no plane (-1), minimizing the Sampson
    data term, the smoothness between neighbouring matches and the cost per plane, from ``labels``.
    Matches that fail the epipolar test (S_F >= sigma^2 chi2_1(level)) get -1. Planes left with fewer
    than 4 matches get -1 too. Returns labels with the keys of ``H`` (and -1).
    """
    from . import _labelling

    opts: PlaneDetectionOptions = as_options(options, PlaneDetectionOptions)
    gen = chk.as_rng(rng)
    t_F, t_H = inlier_thresholds(sigma, level)
    ids = sorted(H)
    F_ok = sampson_F(F, x1, x2) < t_F
    chi2_2 = t_H / sigma**2
    if not ids:
        return np.full(len(x1), -1, dtype=np.int64)
    D = _energy_data(np.stack([sampson_H(H[k], x1, x2) for k in ids]) / sigma**2, F_ok, chi2_2)
    pos = {k: n for n, k in enumerate(ids)}
    init = np.array([pos.get(int(v), -1) for v in labels], dtype=np.int64)
    ei, ej, w = _labelling.neighbour_graph(np.column_stack([x1, x2]), opts.neighbours, opts.smoothness)
    lab, _ = _labelling.minimize(lambda _: D, lambda m: None, [None] * len(ids), init, ei, ej, w, opts.label_cost,
                                 gen)
    out = np.where(lab < 0, -1, np.asarray(ids, dtype=np.int64)[np.maximum(lab, 0)])
    for k in ids:
        if 0 < (out == k).sum() < 4:
            out[out == k] = -1
    return out


def _reassign(planes, X1, x2n, F_ok, t, min_points, width, rounds, fit):
    """Each epipolar inlier to the plane of least Sampson error (15) if below t; refit; repeat.

    All in the normalized frame. Planes left with fewer than min_points points, or with collinear
    ones, are dropped (their points go to the other planes or to no plane). Returns labels 0, 1, ...
    in the order of ``planes`` (minus the dropped ones).
    """

    def assign(Hs):
        while Hs:
            E = _sampson_H_batch(np.stack(Hs), X1, x2n)
            E[:, ~F_ok] = np.inf
            lab = np.argmin(E, axis=0)
            lab[E.min(axis=0) >= t] = -1
            keep = [k for k in range(len(Hs)) if (lab == k).sum() >= min_points
                    and min(_spread(X1[lab == k, :2]), _spread(x2n[lab == k])) > width]
            if len(keep) == len(Hs):
                return lab, Hs
            Hs = [Hs[k] for k in keep]
        return np.full(len(X1), -1, dtype=np.int64), Hs

    labels, Hs = assign(list(planes))
    for _ in range(rounds):
        refits = [fit(labels == k) for k in range(len(Hs))]
        new, Hs = assign([H if H is not None else H_old for H, H_old in zip(refits, Hs)])
        done = np.array_equal(new, labels)
        labels = new
        if done:
            break
    return labels


# -- verification ------------------------------------------------------------------------------------

def _check_H_dict(H, ids) -> dict:
    if H is None:
        return {}
    if not isinstance(H, dict):
        raise TypeError(f"H: expected a dict plane id -> (3, 3) homography or None, got {type(H).__name__}")
    out = {}
    for k, M in H.items():
        if isinstance(k, bool) or not isinstance(k, numbers.Integral):
            raise TypeError(f"H: expected integer plane ids as keys, got {k!r}")
        if int(k) not in ids:
            raise ValueError(f"H: plane {k} is not among the labelled planes {ids}")
        out[int(k)] = chk.check_matrix3(M, f"H[{k}]")
    return out


def _fit_H(x1, x2, sigma):
    """DLT then Sampson LM (fhgraph.estimate_homography); None when the points do not fix an H."""
    from .errors import DegenerateError
    from .refine import estimate_homography

    try:
        return estimate_homography(x1, x2, method="lm", sigma=sigma).H
    except DegenerateError:
        return None


def _verify_plane(x1, x2, given: np.ndarray, t: float, sigma: float, H=None, max_rounds: int = 100):
    """Members (mask) of one plane after verification; see :func:`verify_labels`."""
    if H is not None:
        return given & (sampson_H(H, x1, x2) < t)
    m = given.copy()
    for _ in range(max_rounds):
        if m.sum() < 4:
            break
        Hk = _fit_H(x1[m], x2[m], sigma)
        if Hk is None:
            return np.zeros_like(m)
        err = sampson_H(Hk, x1, x2)
        fail = m & (err >= t)
        if fail.any():
            # peel: only the failures within a factor 2 of the worst one, so that a few gross
            # outliers, which bias the fit, go first and do not drag good points out with them
            m &= ~(fail & (err >= 0.5 * err[fail].max()))
            continue
        passing = given & (err < t)
        if np.array_equal(passing, m):
            break
        m = passing  # given points that the clean fit explains come back
    return m


def verify_labels(x1, x2, labels, H=None, *, sigma=1.0, level=0.99) -> tuple[np.ndarray, dict]:
    """Keep on each plane only the points that its homography explains.

    A point passes plane k when its Sampson error (15) under H_k is below t_H = sigma^2
    chi2_2(level). For each plane k:

    * with ``H[k]`` given: the points labelled k that pass under it are kept (H[k] is not refitted);
    * otherwise H_k is fitted to the points labelled k (normalized DLT, then Sampson LM on (15):
      ``fhgraph.estimate_homography``); while some fail, the failing points whose error is within a
      factor 2 of the worst are put back to -1 and H_k is refitted (a few gross outliers, which bias
      the fit, are so removed first, without dragging good points out with them); once all pass, the
      points labelled k that pass under the final H_k are the plane, refitted until that set is
      stable. On return every kept point passes its plane's final H_k and every removed one fails it
      (or its plane was dropped).

    A plane left with fewer than 4 points, or whose points do not determine a homography (collinear),
    is dropped: all its points get -1. Plane ids are kept (not renumbered); points labelled -1 stay -1.

    Args:
        x1, x2: (N, 2) pixel coordinates in views 1 and 2.
        labels: (N,) ints, -1 = on no plane, k >= 0 = on plane k.
        H: optional dict plane id -> (3, 3) homography in pixels (x2 ~ H x1), used as is for its plane.
        sigma: noise standard deviation in pixels, > 0.
        level: probability, in (0, 1), that a true plane point passes.

    Returns:
        (labels_out, report): labels_out (N,) int64; report: dict plane id -> {"given": number of
        points labelled k on input, "kept": number labelled k on output (0 when dropped)}.
    """
    x1, x2 = chk.check_pair(x1, x2)
    labels = chk.check_labels(labels, len(x1))
    sigma = chk.check_sigma(sigma)
    _, t_H = inlier_thresholds(sigma, level)
    ids = sorted(int(k) for k in np.unique(labels[labels >= 0]))
    given_H = _check_H_dict(H, ids)
    out = labels.copy()
    report = {}
    for k in ids:
        given = labels == k
        m = _verify_plane(x1, x2, given, t_H, sigma, given_H.get(k)) if given.sum() >= 4 else np.zeros_like(given)
        if m.sum() < 4:
            m[:] = False
        out[given & ~m] = -1
        report[k] = {"given": int(given.sum()), "kept": int(m.sum())}
    return out, report


# TEMPORARY public names for fhgraph.api until the detection package lands
robust_F = _robust_F
energy_assignment = _energy_assignment


def assignment_scores(F, H, x1, x2, sigma, t_F, t_H, rule="gric"):
    from types import SimpleNamespace

    from ._auto import _scores

    return _scores(SimpleNamespace(F=F, H=H), x1, x2, sigma, t_F, t_H, rule)


def robust_sigma(x1, x2, *, level=0.99, detection=None):
    from ._auto import robust_sigma as rs

    return rs(x1, x2, level=level, detection=detection)
