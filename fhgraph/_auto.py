"""Automatic estimation from raw matches (``fhgraph.estimate(x1, x2, labels=None)``).

1. A robust F: OpenCV's USAC (``PlaneDetectionOptions.F_method``) at the threshold
   sqrt(sigma^2 chi2_1(level)) px, refined by Sampson LM on its inliers.
2. Outliers: matches whose Sampson error (14) exceeds sigma^2 chi2_1(level) under F.
3. Planes among the inliers: :func:`fhgraph.detect_planes` (3-point homographies compatible with
   F, sequential, a-contrario test, then the energy labelling), then :func:`fhgraph.verify_labels`.
4. Joint refinement on the inliers (with the caller's robust loss, if any).
5. Re-assignment by model selection, for every match: it is an outlier if its epipolar error
   fails the chi-square test above. Otherwise (``PlaneDetectionOptions.assignment``): "energy", the
   default - the labelling energy of :func:`fhgraph.detection.energy_assignment` (Sampson errors of the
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

import numpy as np

from ._errors import DegenerateError
from .detection import (
    PlaneDetectionOptions,
    assignment_scores,
    detect_planes,
    energy_assignment,
    inlier_thresholds,
    robust_F,
)
from .front_end import refine_F, robust_sigma
from .geometry import sampson_F
from .options import as_options
from .verify import verify_labels

#: robust_sigma is imported from here by fhgraph._estimate (sigma="estimate")
__all__ = ["estimate_auto", "robust_sigma"]


def estimate_auto(x1, x2, *, estimate_fn, sigma: float, level: float = 0.99, min_points: int = 8,
                  rng=None, detection=None, **kwargs):
    """See the module docstring; ``estimate_fn`` is :func:`fhgraph.estimate` with labels given."""
    t_F, t_H = inlier_thresholds(sigma, level)
    opts = as_options(detection, PlaneDetectionOptions)
    rule, rounds = opts.assignment, opts.reassignment_rounds
    if len(x1) < 8:
        raise DegenerateError(f"x1, x2: {len(x1)} matches; automatic estimation needs at least 8 to find F "
                              "robustly (label the planes yourself, or use fhgraph.estimate_homography)")
    F = robust_F(x1, x2, t_F, 0.999, opts, refine_F)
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
        new_labels, new_inl, total = assignment_scores(r.F, r.H, x1, x2, sigma, t_F, t_H,
                                                     "chi2" if rule == "energy" else rule)
        if rule == "energy":
            new_labels = energy_assignment(x1, x2, r.F, r.H, labels, sigma=sigma, level=level, options=opts, rng=rng)
        if total >= best_total:
            break
        best, best_total, best_sets = r, total, (labels.copy(), inl.copy())
        if np.array_equal(new_labels, labels) and np.array_equal(new_inl, inl):
            break
        labels, inl = new_labels, new_inl
    labels, inl = best_sets
    return best, labels, inl
