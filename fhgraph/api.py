"""``fhgraph.estimate``: the public entry point, composing detection and refinement.

With labels given it checks the arguments and hands them to :func:`fhgraph.refine.estimate_labelled`.
With ``labels=None`` it composes the robust front end (:mod:`fhgraph.detection`: a robust F and plane
detection; :mod:`fhgraph.verify`: label verification) with the refinement, and re-assigns the matches by model selection;
the detection never calls back into the refinement.

Automatic estimation from raw matches, step by step:

1. A robust F: OpenCV's USAC (``PlaneDetectionOptions.F_method``) at the threshold
   sqrt(sigma^2 chi2_1(level)) px, refined by Sampson LM on its inliers.
2. Outliers: matches whose Sampson error (14) exceeds sigma^2 chi2_1(level) under F.
3. Planes among the inliers: :func:`fhgraph.detect_planes` (3-point homographies compatible with
   F, sequential, a-contrario test, then the energy labelling), then :func:`fhgraph.verify_labels`.
4. Joint refinement on the inliers (with the caller's robust loss, if any).
5. Re-assignment by model selection, for every match: it is an outlier if its epipolar error
   fails the chi-square test above. Otherwise (``PlaneDetectionOptions.assignment``): "energy", the
   default - the labelling energy of the detection (Sampson errors of the refined homographies,
   smoothness between neighbouring matches, a cost per plane); "chi2" - it goes to the plane k
   whose test S_H,k <= sigma^2 chi2_2(level) passes (the one with the smallest S_H,k if several),
   else to no plane; "gric" - to the plane or to "no plane" with the smallest GRIC score (Torr
   1998): S_H,k / sigma^2 + 2 ln 4 for a plane (a 2-dimensional model manifold in the 4-dimensional
   space of a match; only planes passing the test), S_F / sigma^2 + 3 ln 4 for no plane
   (3-dimensional). The total score, with these per-match scores and a fixed cost chi2_1(level) +
   3 ln 4 per outlier (the score of the worst acceptable match on no plane), decides when to stop
   (also for "energy", whose labels it scores by the chi2 rule's total). Planes left with fewer than
   ``AUTO_MIN_POINTS`` matches are dissolved. Steps 4-5 repeat while the labels change and the total
   score drops (``reassignment_rounds``, 5).

The probability level is ``AUTO_LEVEL`` (0.99) and the smallest plane ``AUTO_MIN_POINTS`` (8).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from . import _checks as chk
from .errors import DegenerateError
from .geometry import sampson_F, sampson_H
from .options import SolverOptions, as_options
from .detection import (
    PlaneDetectionOptions,
    assignment_scores,
    detect_planes,
    energy_assignment,
    inlier_thresholds,
    robust_F,
)
from .front_end import refine_F, robust_sigma
from .refine import METHODS, PARAMETERIZATIONS, cost_terms, estimate_labelled
from .results import TwoViewResult
from .verify import verify_labels

__all__ = ["estimate", "AUTO_LEVEL", "AUTO_MIN_POINTS"]

#: the chi-square probability level of the tests of automatic estimation
AUTO_LEVEL = 0.99
#: planes of automatic estimation with fewer matches are dissolved
AUTO_MIN_POINTS = 8


def estimate(x1, x2, labels, *, method: str = "joint", sigma=1.0, parameterization: str = "reduced",
             initial=None, options=None, priors=None, robust=None, relief=0.0, detection=None, rng=None,
             K=None, K1=None, K2=None) -> TwoViewResult:
    """Estimate F and the homography H_k of every labelled plane from point matches.

    Args:
        x1, x2: (N, 2) pixel coordinates in views 1 and 2 (OpenCV's (N, 1, 2) and float32 accepted);
            row i of one matches row i of the other.
        labels: (N,) integers: -1 = the point lies on no known plane, k >= 0 = on plane k (ids need
            not be contiguous). ``None``: find outliers and planes from the matches (robust F,
            :func:`fhgraph.detect_planes`, joint refinement, re-assignment by model selection; see
            :mod:`fhgraph.api` for the steps and thresholds); the result's ``labels`` are then -1 for
            points on no plane and for outliers, and ``inliers`` is False for outliers.
        method: "joint" (the paper's SIMU: cost (16) over e2, R, v_k), "separate" (its LM: F by
            Sampson LM on all points, each H_k by Sampson LM on its own points) or "linear" (its
            NORM: normalized 8-point F with rank 2 enforced, normalized DLT for each H_k).
        sigma: noise standard deviation in pixels (isotropic, per coordinate, both images), or
            "estimate": the a posteriori sigma^2 = final_cost / dof with dof = N_off + 2 sum_k N_k -
            (7 + 3n) (joint); for "separate" each model gets its own, cost / (N - 7) for F (on all
            points) and cost / (2 N_k - 8) for H_k; ``result.sigma`` is then the joint or F value.
            With labels=None, "estimate" measures the noise level before any threshold is set: the
            robust scale of the Sampson distances to a robust F (:func:`fhgraph.detection.robust_sigma`),
            used for the detection and the estimate, and reported as ``result.sigma``. Detection
            thresholds scale with sigma: a sigma well above the corners' noise merges planes and
            bends F (Corridor, 55 pairs, mean Zhang distance to the calibrated F: 8.12 px at sigma 1,
            5.84 at 0.5, 5.09 with "estimate", 5.04 for F alone), while real planes that are not
            flat at that noise level (facades) split (AdelaideRMF-H: 21.0% of the hand labels
            missed with "estimate", 5.3% at sigma 1; its F is closer to the hand inliers: median
            Sampson distance 0.228 against 0.277 px). For the best F use "estimate"; to segment
            planes, a sigma that matches how flat they are.
        parameterization: "reduced" (eqs. 7, 9: 9 + 3n parameters) or "full" (eqs. 3, 4: 12 + 3n);
            only used by method="joint".
        initial: optional warm start: {"F": (3, 3), "H": {plane id: (3, 3)}} (either part may be
            missing; what is missing comes from the linear estimates), or a previous result.
        options: :class:`SolverOptions` or a dict of its field names.
        priors: optional list of priors (see :mod:`fhgraph.priors`), factors in the same graph.
        robust: optional :class:`fhgraph.RobustLoss` applied to each point's Sampson distance (IRLS);
            ``result.robust_cost`` is then sum_i rho(r_i) (pixels squared), reported apart.
        relief: how far each plane's points may lie off their plane's homography, along their
            epipolar lines (:mod:`fhgraph.geometry.relief`): 0.0 = the paper's model (flat planes);
            a number of pixels for every plane or a dict plane id -> pixels; "estimate": tau_k of
            each plane from its own points by variance components (kept at 0 unless an F test at
            level ``fhgraph.refine.RELIEF_LEVEL`` says the plane is not flat; shrunk toward the
            pair's pooled relief; :func:`fhgraph.geometry.relief.estimate_reliefs`). The relief only
            adds variance along each plane point's epipolar direction, so its epipolar information
            is kept. ``result.relief`` gives tau_k. Only for method="joint" (any parameterization,
            also with K). A given tau far above sigma (tens of sigma) leaves v_k weakly determined
            and slows Levenberg-Marquardt.
        detection: with labels=None, a :class:`fhgraph.PlaneDetectionOptions` or a dict of its field
            names (the probability level and the smallest plane are ``AUTO_LEVEL`` and
            ``AUTO_MIN_POINTS``).
        rng: with labels=None, the random generator of the plane detection (numpy Generator, int
            seed, or None for seed 0, so that the default call is reproducible).
        K, K1, K2: calibrated cameras: (3, 3) intrinsics of view 1 (K1) and view 2 (K2), or ``K`` for
            both. The estimate is then R, t and a normal n_k per plane (one consistent model:
            F = K2^-T [t]_x R K1^-1, H_k = K2 (R + t n_k^T) K1^-1), reported as ``E``, ``R``, ``t``,
            ``n`` beside F and H (see :func:`fhgraph.refine.estimate_calibrated`); ``parameterization``
            is not used.

    Returns:
        :class:`TwoViewResult`.

    Raises:
        ValueError / TypeError for misuse (naming the argument); :class:`DegenerateError` when the
        data do not determine F or a plane's H.

    The nonlinear refinement runs in a frame where each image is centred and both share one scale s
    (Sampson errors scale by s^2, the minimizer is unchanged); results, costs and residuals are in
    pixels. Points on a plane contribute only the homography term (15) (Appendix B).
    """
    x1, x2 = chk.check_pair(x1, x2)
    method = chk.check_choice(method, "method", METHODS)
    parameterization = chk.check_choice(parameterization, "parameterization", PARAMETERIZATIONS)
    sigma = chk.check_sigma(sigma, allow_estimate=True)
    opts: SolverOptions = as_options(options)
    if K is not None and (K1 is not None or K2 is not None):
        raise ValueError("K, K1, K2: give K (both views) or K1 and K2, not both")
    if (K1 is None) != (K2 is None):
        raise ValueError("K1, K2: give both intrinsics (or K for both views)")
    calib = {"K1": K, "K2": K} if K is not None else {"K1": K1, "K2": K2}
    if labels is None:
        if isinstance(relief, dict):
            raise ValueError("relief: a dict plane id -> pixels needs labels; with labels=None pass a number or "
                             "'estimate'")
        return _estimate_auto(x1, x2, method=method, sigma=sigma, parameterization=parameterization,
                              initial=initial, options=opts, priors=priors, robust=robust, relief=relief,
                              detection=detection, rng=chk.as_rng(0 if rng is None else rng), calib=calib)
    if detection is not None:
        raise ValueError("detection: only used with labels=None (automatic plane and outlier detection)")
    if rng is not None:
        raise ValueError("rng: only used with labels=None (the plane detection is random; with labels given "
                         "the estimate is deterministic)")
    return estimate_labelled(x1, x2, labels, method=method, sigma=sigma, parameterization=parameterization,
                             initial=initial, options=opts, priors=priors, robust=robust, relief=relief, **calib)


def _estimate_auto(x1, x2, *, method, sigma, parameterization, initial, options, priors, robust, relief, detection,
                   rng, calib):
    """labels=None: detection + refinement + re-assignment; full-length labels and inliers."""
    if initial is not None:
        raise ValueError("initial: not supported with labels=None")
    if method == "linear" and robust is not None:
        raise ValueError("robust: the linear method takes no robust loss; use method='joint' or 'separate'")
    opts = as_options(detection, PlaneDetectionOptions)
    if sigma == "estimate":  # from the matches themselves, before any threshold is set
        sigma = robust_sigma(x1, x2, detection=opts)
    level, min_points = AUTO_LEVEL, AUTO_MIN_POINTS
    t_F, t_H = inlier_thresholds(sigma, level)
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
            r = estimate_labelled(x1[inl], x2[inl], labels[inl], method=method, sigma=sigma,
                                  parameterization=parameterization, options=options, priors=priors, robust=robust,
                                  relief=relief, **calib)
            if r.F is None:  # calibrated, a pure rotation: no epipolar geometry to re-assign by
                return _rotation_auto(r, x1, x2, labels, inl, calib)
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
    ids = sorted(best.H)
    residuals, _ = cost_terms(best.F, [best.H[k] for k in ids], ids, x1, x2, labels)
    return replace(best, labels=labels, inliers=inl, residuals=residuals)


def _rotation_auto(r, x1, x2, labels, inl, calib):
    """A rotation-only result (no F) on the inliers of the robust F, as full-length labels and inliers;
    every residual is the Sampson distance (15) to the infinite homography K2 R K1^-1."""
    full = np.full(len(x1), -1)
    full[inl] = labels[inl]
    K1, K2 = (np.asarray(calib[k], dtype=float) for k in ("K1", "K2"))
    res = np.sqrt(sampson_H(K2 @ r.R @ np.linalg.inv(K1), x1, x2))
    return replace(r, labels=full, inliers=inl.copy(), residuals=res)
