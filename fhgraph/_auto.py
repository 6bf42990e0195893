"""Automatic estimation from raw matches (``fhgraph.estimate(x1, x2, labels=None)``).

1. A robust F: OpenCV's USAC (``PlaneDetectionOptions.F_method``) at the threshold
   sqrt(sigma^2 chi2_1(level)) px, refined by Sampson LM on its inliers.
2. Outliers: matches whose Sampson error (14) exceeds sigma^2 chi2_1(level) under F.
3. Planes among the inliers: :func:`fhgraph.detect_planes` (3-point homographies compatible with
   F, sequential, a-contrario test, then the energy labelling), then :func:`fhgraph.verify_labels`.
4. Joint refinement on the inliers (with the caller's robust loss, if any).
5. Re-assignment by model selection, for every match: it is an outlier if its epipolar error
   fails the chi-square test above. Otherwise (``PlaneDetectionOptions.assignment``): "energy", the
   default - the labelling energy of :func:`fhgraph.planes._energy_assignment` (Sampson errors of the
   refined homographies, smoothness between neighbouring matches, a cost per plane); "chi2" - it
   goes to the plane k whose test S_H,k <= sigma^2 chi2_2(level) passes (the one with
   the smallest S_H,k if several), else to no plane; "gric" - to the plane or to "no plane" with the
   smallest GRIC score (Torr 1998): S_H,k / sigma^2 + 2 ln 4 for a plane (a 2-dimensional model
   manifold in the 4-dimensional space of a match; only planes passing the test), S_F / sigma^2 +
   3 ln 4 for no plane (3-dimensional). The total score, with these per-match scores and a fixed
   cost chi2_1(level) + 3 ln 4 per outlier (the score of the worst acceptable match on no plane),
   decides when to stop (also for "energy", whose labels it scores by the chi2 rule's total). Planes
   left with fewer than ``min_points`` matches are dissolved. Steps
   4-5 repeat while the labels change and the total score drops (``reassignment_rounds``, 5).

The defaults: level 0.99, min_points 8.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import DegenerateError
from .geometry import sampson_F, sampson_H

__all__ = ["estimate_auto", "robust_sigma"]

_LN4 = math.log(4.0)


def _scores(r, x1, x2, sigma, t_F, t_H, rule="gric"):
    """(labels, inliers, total score) of all matches under a result's F and H."""
    n = len(x1)
    sF = sampson_F(r.F, x1, x2) / sigma**2
    inl = sF * sigma**2 < t_F
    best = sF + 3 * _LN4
    lab = np.full(n, -1)
    for k, H in r.H.items():
        sH = sampson_H(H, x1, x2) / sigma**2
        if rule == "gric":
            cand = inl & (sH * sigma**2 <= t_H) & (sH + 2 * _LN4 < best)
        else:  # chi2: any plane whose test passes beats "no plane"; the best such plane wins
            cand = inl & (sH * sigma**2 <= t_H) & ((lab < 0) | (sH + 2 * _LN4 < best))
        lab[cand] = k
        best = np.where(cand, sH + 2 * _LN4, best)
    out_cost = t_F / sigma**2 + 3 * _LN4
    total = float(np.sum(np.where(inl, best, out_cost)))
    return lab, inl, total


#: the noise levels (pixels) a robust F is first sought at by :func:`robust_sigma`, in turn
_SIGMA_PROBES = (2.0, 8.0)


def robust_sigma(x1, x2, *, level: float = 0.99, detection=None) -> float:
    """The noise level (pixels per coordinate) of raw matches, for ``sigma="estimate"`` with
    ``labels=None``: the scale of the signed Sampson distances to a robust F.

    A robust F at a generous noise level (2 px, then 8 px if too few matches agree) gives signed
    Sampson distances r_i, about N(0, sigma^2) for the matches it explains. sigma is then the robust
    scale 1.4826 median |r_i| over the matches within 3 sigma, iterated from the probe level to its
    fixed point (wrong matches lie far outside and drop out); at most 20 rounds, at least 1e-3 px.
    Then the same once more with a robust F found at the threshold of that sigma. When the scene
    looks planar (:func:`_planar_scale`: the dominant homography's errors are noise, not parallax,
    and it explains 90% of what F explains), sigma comes from the homography's Sampson errors.
    """
    from .options import as_options
    from .planes import PlaneDetectionOptions, _robust_F, inlier_thresholds

    opts = as_options(detection, PlaneDetectionOptions)
    if len(x1) < 8:
        raise DegenerateError(f"x1, x2: {len(x1)} matches; sigma='estimate' needs at least 8 to find F robustly "
                              "(pass sigma in pixels and label the planes yourself, or use "
                              "fhgraph.estimate_homography)")

    def scale(F, s):  # the fixed point of s = 1.4826 median |r| over |r| < 3 s, from s
        return _fixed_scale(sampson_F(F, x1, x2), s, 9.0, lambda m: 1.4826 * math.sqrt(m))

    for probe in _SIGMA_PROBES:
        F = _robust_F(x1, x2, inlier_thresholds(probe, level)[0], 0.999, opts)
        s = None if F is None else scale(F, probe)
        if s is None:
            continue
        # the probe's F was refined on every match within its generous bound, wrong ones near their
        # epipolar lines included: once more at the scale found, which such matches no longer bias
        F2 = _robust_F(x1, x2, inlier_thresholds(s, level)[0], 0.999, opts)
        s2 = None if F2 is None else scale(F2, s)
        F, s = (F2, s2) if s2 is not None else (F, s)
        return _planar_scale(x1, x2, F, s, probe, level) or s
    raise DegenerateError("sigma='estimate': no robust F explains 8 or more of the matches at a noise level of "
                          f"up to {_SIGMA_PROBES[-1]:g} px, so the noise level cannot be estimated; pass sigma in "
                          "pixels")


def _fixed_scale(d2: np.ndarray, start: float, bound: float, to_sigma) -> float | None:
    """The fixed point of sigma = to_sigma(median of the squared errors d2 below bound sigma^2),
    from ``start`` (at most 20 rounds, relative change 1e-3; at least 1e-3 px); None when fewer
    than 8 errors stay below the bound."""
    sigma = start
    for _ in range(20):
        near = d2 < bound * sigma**2
        if near.sum() < 8:
            return None
        new = max(float(to_sigma(float(np.median(d2[near])))), 1e-3)
        done = abs(new - sigma) <= 1e-3 * sigma
        sigma = new
        if done:
            break
    return sigma if np.sum(d2 < bound * sigma**2) >= 8 else None


def _planar_scale(x1, x2, F, s_F, probe, level):
    """The noise level from one homography when the scene looks planar, else None.

    In a planar scene F is not determined and its Sampson distances, fitted to noise, understate
    sigma (by about 0.6 in simulations). The dominant homography (OpenCV's MAGSAC at the ``probe``
    level) gives sigma_H, the fixed point of sqrt(median S_H / (2 ln 2)) over the matches within the
    99.73% bound of chi2_2 (S_H / sigma^2 ~ chi2_2 on the plane). The scene counts as planar when
    sigma_H <= 2.5 s_F (the homography's errors are noise, not parallax: low-parallax pairs of a
    sequence give 4-9x) and the homography explains 90% or more of the matches that F explains at
    sigma_H."""
    import cv2

    from .planes import inlier_thresholds

    try:
        H, _ = cv2.findHomography(x1.astype(np.float64), x2.astype(np.float64), cv2.USAC_MAGSAC,
                                  float(np.sqrt(inlier_thresholds(probe, level)[1])), maxIters=2000,
                                  confidence=0.999)
    except cv2.error:
        return None
    if H is None or not np.all(np.isfinite(H)):
        return None
    sH = sampson_H(H, x1, x2)
    sigma = _fixed_scale(sH, probe, 11.83, lambda m: math.sqrt(m / (2.0 * math.log(2.0))))
    if sigma is None or sigma > 2.5 * s_F:
        return None
    t_F, t_H = inlier_thresholds(sigma, level)
    return sigma if np.sum(sH < t_H) >= 0.9 * np.sum(sampson_F(F, x1, x2) < t_F) else None


def estimate_auto(x1, x2, *, estimate_fn, sigma: float, level: float = 0.99, min_points: int = 8,
                  rng=None, detection=None, **kwargs):
    """See the module docstring; ``estimate_fn`` is :func:`fhgraph.estimate` with labels given."""
    from .options import as_options
    from .planes import (
        PlaneDetectionOptions,
        _robust_F,
        detect_planes,
        _energy_assignment,
        inlier_thresholds,
        verify_labels,
    )

    t_F, t_H = inlier_thresholds(sigma, level)
    opts = as_options(detection, PlaneDetectionOptions)
    rule, rounds = opts.assignment, opts.reassignment_rounds
    if len(x1) < 8:
        raise DegenerateError(f"x1, x2: {len(x1)} matches; automatic estimation needs at least 8 to find F "
                              "robustly (label the planes yourself, or use fhgraph.estimate_homography)")
    F = _robust_F(x1, x2, t_F, 0.999, opts)
    if F is None:
        raise DegenerateError("no epipole can be found: robust F estimation found no consistent set of 8 or more "
                              "matches (all matches on one plane? use fhgraph.estimate_homography)")
    labels = detect_planes(x1, x2, sigma=sigma, F=F, min_points=min_points, level=level, rng=rng, options=opts)
    inl = sampson_F(F, x1, x2) < t_F
    sub, _ = verify_labels(x1[inl], x2[inl], labels[inl], sigma=sigma, level=level)
    labels = np.full(len(x1), -1)
    labels[inl] = sub
    best, best_total = None, np.inf
    for _ in range(rounds):
        for k in np.unique(labels[labels >= 0]):
            if np.sum(labels == k) < min_points:
                labels[labels == k] = -1
        try:
            r = estimate_fn(x1[inl], x2[inl], labels[inl], sigma=sigma, **kwargs)
        except DegenerateError:
            if best is not None:
                break
            raise
        new_labels, new_inl, total = _scores(r, x1, x2, sigma, t_F, t_H, "chi2" if rule == "energy" else rule)
        if rule == "energy":
            new_labels = _energy_assignment(x1, x2, r.F, r.H, labels, sigma=sigma, level=level, options=opts, rng=rng)
        if total >= best_total:
            break
        best, best_total, best_sets = r, total, (labels.copy(), inl.copy())
        if np.array_equal(new_labels, labels) and np.array_equal(new_inl, inl):
            break
        labels, inl = new_labels, new_inl
    labels, inl = best_sets
    return best, labels, inl
