"""The robust initial F of plane detection: OpenCV's USAC, then rounds of refinement on its inliers.

OpenCV is called here for the initial F, in :mod:`fhgraph.detection.scale` for the planar-scene
check and in :mod:`fhgraph.detection.neighbours` for the matches' nearest neighbours; the rest of the
detection package is numpy and PyMaxflow. The Sampson refinement of F belongs to the refinement layer
(GTSAM), which this package never imports: it is passed in as ``refine_F``.
"""

from __future__ import annotations

import numpy as np

from ..geometry import normalize_matrix, sampson_F
from .options import PlaneDetectionOptions
from .subsample import distinct_matches, stratified_subsample

__all__ = ["ADAPTIVE_INLIER_RATIO", "refit_F", "robust_F"]

#: F_method="adaptive": below this inlier ratio of the first (USAC_ACCURATE) F, MAGSAC++ is tried too
ADAPTIVE_INLIER_RATIO = 0.35


def robust_F(x1, x2, t_F: float, confidence: float, opts: PlaneDetectionOptions, refine_F=None):
    """F (3, 3) in pixels from OpenCV USAC plus Sampson refinement on its inliers, or None.

    Args:
        x1, x2: (N, 2) float pixel coordinates in views 1 and 2.
        t_F: inlier bound on the Sampson error (14), pixels^2 (OpenCV gets sqrt(t_F) pixels).
        confidence: OpenCV's RANSAC confidence, in (0, 1).
        opts: ``F_method``, ``F_max_iterations``, ``F_max_matches`` (OpenCV sees at most that many
            matches, a :func:`fhgraph.detection.subsample.stratified_subsample`; its F is then scored
            and refined on all of them) and ``F_refinement_rounds`` are read.
        refine_F: callable (x1, x2, F0) -> F (3, 3) refining F on the given matches from F0 (raising
            ValueError when it cannot); with it, up to ``opts.F_refinement_rounds`` rounds refit F on its inliers
            and recount them, while the MSAC cost does not grow (:func:`refit_F`). None: OpenCV's F is kept.

    Returns:
        F (3, 3), unit Frobenius norm, or None when OpenCV fails or fewer than 8 matches are inliers.
    """
    import cv2

    methods = {"magsac": [cv2.USAC_MAGSAC], "accurate": [cv2.USAC_ACCURATE],
               "both": [cv2.USAC_ACCURATE, cv2.USAC_MAGSAC], "adaptive": [cv2.USAC_ACCURATE, cv2.USAC_MAGSAC]
               }[opts.F_method]
    # OpenCV's USAC runs out of memory (bad_alloc) at about 50,000 matches and takes the process down
    # (segfault) at about 70,000: it only ever sees a stratified subsample; all matches are scored after
    sub = stratified_subsample(x1, opts.F_max_matches, np.random.default_rng(0))
    # OpenCV would score each copy of a repeated match as one more inlier: it sees every distinct match
    # once, as the noise estimate's planar check does (there copies collapsed the noise level; here the
    # copies of 6 wrong matches of the test of that did not change the F)
    sub = sub[distinct_matches(x1[sub], x2[sub])]
    best, best_cost = None, np.inf
    for method in methods:
        if best is not None and opts.F_method == "adaptive" \
                and np.mean(sampson_F(best, x1, x2) < t_F) >= ADAPTIVE_INLIER_RATIO:
            break  # enough inliers: the first estimate is trusted
        try:
            F, _ = cv2.findFundamentalMat(x1[sub].astype(np.float64), x2[sub].astype(np.float64), method,
                                          float(np.sqrt(t_F)), float(confidence), int(opts.F_max_iterations))
        except cv2.error as exc:
            if "Insufficient memory" in str(exc) or "bad_alloc" in str(exc):
                raise MemoryError(f"OpenCV's findFundamentalMat ran out of memory on {len(sub)} matches") from exc
            continue
        if F is None or F.shape != (3, 3) or not np.all(np.isfinite(F)):
            continue
        F = refit_F(normalize_matrix(F), x1, x2, t_F, opts, refine_F)
        if F is None:
            continue
        cost = float(np.minimum(sampson_F(F, x1, x2), t_F).sum())  # MSAC score on all matches
        if cost < best_cost:
            best, best_cost = F, cost
    return best


def refit_F(F, x1, x2, t_F, opts, refine_F):
    """F (3, 3) after the refinement rounds of :func:`robust_F` on its inliers at the bound t_F
    (pixels^2), from a given F, or None (fewer than 8 inliers).

    Each round refines F on the current inliers and is kept unless it raises the MSAC cost
    sum_i min(S_i, t_F) over all matches (S_i the Sampson error (14)). (Requiring the inlier set not
    to shrink instead made the outcome hang on one match at the bound: on the SIFT matches of Corridor
    frames 0 and 4 a refinement that brought the matches' noise scale from 0.206 to 0.174 px was
    refused for losing one of 222 inliers, or taken, depending on OpenCV's minimal samples, and
    fhgraph's F was 1.34x or 0.92x MAGSAC's distance to the cameras' F under 0.02 px shifts of the
    matches.)"""
    d = sampson_F(F, x1, x2)
    inl = d < t_F
    cost = float(np.minimum(d, t_F).sum())
    for _ in range(opts.F_refinement_rounds if refine_F is not None else 0):
        if inl.sum() < 8:
            break
        try:
            F_new = refine_F(x1[inl], x2[inl], F)
        except ValueError:  # DegenerateError included: keep the current F
            break
        d = sampson_F(F_new, x1, x2)
        new, new_cost = d < t_F, float(np.minimum(d, t_F).sum())
        if new_cost > cost:
            break
        F, stop, inl, cost = F_new, np.array_equal(new, inl), new, new_cost
        if stop:
            break
    return F if inl.sum() >= 8 else None
