"""``fhgraph.estimate``: the public entry point, composing detection and refinement.

With labels given it checks the arguments and hands them to :func:`fhgraph.refine.estimate_labelled`.
With ``labels=None`` it composes the robust front end (:mod:`fhgraph.detection`: a robust F and plane
detection; :mod:`fhgraph.verify`: label verification) with the refinement, and re-assigns the matches by model selection;
the detection never calls back into the refinement.

Automatic estimation from raw matches, step by step (labels: k >= 0 plane k, -1 a correct match on
no plane, -2 an outlier; :mod:`fhgraph.detection.tolerance`):

0. The noise level: with ``sigma="auto"`` (the default) or ``"estimate"``, sigma is measured from the
   matches (:func:`fhgraph.detection.robust_sigma`). With "auto", planes and outliers are then sought
   at sigma_P = max(sigma, ``AUTO_PLANE_SIGMA``) (1 px: real planes have relief, real keypoints
   heavier tails than a Gaussian); otherwise at sigma_P = sigma.
1. A robust F: OpenCV's USAC (``PlaneDetectionOptions.F_method``, on a stratified subsample of at
   most ``F_max_matches``) at the threshold sqrt(sigma_P^2 chi2_1(level)) px, refined by Sampson LM on
   its inliers.
2. Outliers (-2): matches whose Sampson error (14) exceeds sigma_P^2 chi2_1(level) under F. With
   ``planes=False`` F alone is then refined on the matches within sigma^2 chi2_1(level): done.
   One homography (here for ``planes=False``, after step 3 otherwise): when a single homography
   holds the matches and the others show no parallax - fewer than a plane's minimum (below) of them
   on the epipolar lines of one F = [e2]x H, or no more than chance puts there (the a-contrario test
   of :mod:`fhgraph.detection.parallax`, at ``PARALLAX_NFA_SHARE`` = 0.1 of the detection's
   ``max_nfa``) - they cannot be told from wrong matches, which the freedom
   of F fits (F = [e2]x H fits any 2 matches off the homography exactly): the matches off it are
   outliers and, without intrinsics, the homography alone is estimated (``Status.HOMOGRAPHY_ONLY``,
   F None); with K1, K2 the calibrated estimate of its matches (``Status.ROTATION_ONLY`` or
   ``PLANAR_AMBIGUOUS``).
3. Planes among the inliers of a stratified subsample of at most ``max_matches`` matches:
   :func:`fhgraph.detect_planes` (3-point homographies compatible with F, sequential, a-contrario
   test, then the energy labelling, whose cost per plane is multiplied by max(1, n /
   ``AUTO_COST_MATCHES``) for n matches searched), then :func:`fhgraph.verify_labels`; with more
   matches than that, the subsample's planes (refined on it) label every match by the chi2 rule.
   One plane found and no parallax off it: one homography (above).
4. Joint refinement on the inliers (with the caller's robust loss, if any), warm-started.
5. Re-assignment by model selection, for every match: it is an outlier if its epipolar error
   fails the chi-square test above. Otherwise (``PlaneDetectionOptions.assignment``): "energy", the
   default (and "chi2" above ``max_matches`` matches) - the labelling energy of the detection
   (Sampson errors of the refined homographies, smoothness between neighbouring matches, a cost per
   plane); "chi2" - it goes to the plane k whose test S_H,k <= sigma_k^2 chi2_2(level) passes (the one
   with the smallest S_H,k if several), else to no plane; "gric" - to the plane or to "no plane" with
   the smallest GRIC score (Torr 1998): S_H,k / sigma_k^2 + 2 ln 4 for a plane (a 2-dimensional model
   manifold in the 4-dimensional space of a match; only planes passing the test), S_F / sigma^2 +
   3 ln 4 for no plane (3-dimensional). sigma_k is sigma, or with "auto" each plane's own tolerance
   sqrt(sigma^2 + tau_k^2), tau_k its relief (:func:`fhgraph.detection.plane_tolerances`). The total
   score, with these per-match scores and a fixed cost chi2_1(level) + 3 ln 4 per outlier, decides
   when to stop (also for "energy", whose labels it scores by the chi2 rule's total). Planes with
   fewer than max(``AUTO_MIN_POINTS``, N / ``AUTO_SUPPORT_DIVISOR``) matches are dissolved (8 up to
   N = 4000, 200 at 10^5). Steps 4-5 repeat while the labels change and the total score drops
   (``reassignment_rounds``, 5).
6. With "auto", F and the H_k are refined once more at the measured noise: on the matches within
   sigma^2 chi2_1(level) of the robust F found at that noise while measuring it (step 0), each plane
   by its flat core at the noise (:func:`fhgraph.detection.plane_cores`: the largest set of its
   matches that one homography compatible with F explains within sigma^2 chi2_2(level)), its other
   matches by their epipolar term (planes with fewer than 8 matches within the bound keep all
   theirs), with a Cauchy loss at ``NOISE_CAUCHY`` sigma unless the caller passes ``robust``. The
   labels returned stay those of step 5: the planes at their search tolerance. A plane
   found at 1 px holds matches whose parallax off it is measurable at a noise of 0.1-0.4 px (its
   relief, points near it): their homography terms made F 1.6x MAGSAC's Zhang distance on SIFT
   matches of the Corridor frames (median of 34 pairs; 0.81x with the cores, 0.72x with the loss
   as well; ``benchmarks/results/raw_real.md``). So H_k is the homography of plane k's core: on
   rendered flat planes 4x more accurate than the search's (median RMS transfer error 0.030 ->
   0.007 px over 132 planes), but where the search merged planes (parallax below its tolerance) the
   matches of the other pieces keep label k and miss H_k: 4.4% of the plane-labelled SIFT matches
   of 34 Corridor pairs fail their plane's search bound under the returned H_k, up to 76 px
   (AdelaideRMF-H: 1.8%, up to 14 px); ``result.residuals`` shows them.
7. The matches on no plane of the last refinement (step 6 with "auto", else step 5; also
   ``planes=False``) are tested leave-one-out (:func:`fhgraph.uncertainty.deletion_statistics`: a
   match's residual under the estimate refitted without it, against that residual's covariance, above
   chi2_1(level)); those that fail are outliers, and the estimate is refitted without them (at most
   ``DELETION_ROUNDS`` times; not when their Cook's distances add up to less than
   ``DELETION_INFLUENCE``, a move below half a standard deviation). A wrong match beyond the other
   matches, where they constrain F weakly, pulls F onto itself and passes the usual test (a match 10 px
   off the true epipolar line left at 1.3 px, the epipole moved by 40 px). Measured side by side when
   this test came in: the epipole's NEES at 1 px noise with 50 wrong matches among 290 (the scene of
   ``benchmarks/bench_raw_covariance.py``, 40 draws), mean 13.5 -> 10.0, share above the chi2_2 99%
   bound 0.28 -> 0.23; AdelaideRMF-H (2 runs), the median Sampson distance of the hand-labelled inliers
   0.2556 -> 0.2470 px with the same misclassification (5.34%), at 4-7% more time (min of 3 runs;
   refitting whenever a match fails: 0.2461 px).
8. A match on no plane is an outlier as well when its leverage (the share of F's information along some
   direction that it holds alone) exceeds ``LEVERAGE_MAX`` and ``LEVERAGE_FACTOR`` times the mean
   leverage of the matches on no plane, when they are more than ``LEVERAGE_SPARE`` beyond the
   parameters they determine, and when leaving it out would move the estimate by ``DELETION_INFLUENCE``
   or more: then its own test cannot see its error (a wrong match 7.6 px off its true epipolar line,
   fitted at 0.4 px, leave-one-out statistic 2.3, leverage 0.94, the epipole 8 standard deviations
   off). With planes, correct matches on no plane stay below such a leverage in simulations (at most
   0.23 over 6,700), while the wrong ones the other tests keep have a median of 0.59; F alone
   (``planes=False``) can rest on a correct match of leverage 0.63, which moves F by 0.1 standard
   deviation (Cook's distance 0.01) and stays. Measured side by side: the epipole's NEES at 1 px noise
   with 50 wrong matches among 290 (``benchmarks/bench_raw_covariance.py``, 200 draws) 13.9 -> 3.5,
   share above the chi2_2 99% bound 0.21 -> 0.08 (at 0.3 px 5.7 -> 2.3, 0.10 -> 0.025); F's error (18)
   on 100 synthetic scenes with 30% / 50% wrong matches, geometric mean of new / old 0.91 / 0.89
   (``planes=False`` 0.87 / 0.85); AdelaideRMF-H the same labels, F changed on 2 of 19 scenes by at
   most 2% (2 runs); work: 3% more function calls at 500 matches with 30% wrong (6 more LM solves over
   8 scenes), 1% on AdelaideRMF-H.

The probability level is ``AUTO_LEVEL`` (0.99). Measured choices: ``benchmarks/results/raw.md``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np

from . import _checks as chk
from .errors import DegenerateError
from .geometry import enforce_rank2, left_null_vector, sampson_F, sampson_H
from .options import SolverOptions, as_options
from .detection import (
    NO_PLANE,
    OUTLIER,
    PlaneDetectionOptions,
    assignment_scores,
    detect_planes,
    energy_assignment,
    inlier_thresholds,
    neighbour_graph,
    plane_cores,
    plane_tolerances,
    robust_F,
    stratified_subsample,
)
from .detection.compatible import dlt_fit
from .detection.parallax import parallax_log10_nfa
from .detection.subsample import distinct_matches
from .detection.thresholds import chi2_quantile
from .front_end import refine_F, robust_sigma
from .refine import METHODS, PARAMETERIZATIONS, cost_terms, estimate_homography, estimate_labelled
from .results import Status, TwoViewResult
from .robust import RobustLoss
from .uncertainty import deletion_statistics
from .verify import verify_labels

__all__ = ["estimate", "AUTO_LEVEL", "AUTO_MIN_POINTS", "AUTO_PLANE_SIGMA", "AUTO_SUPPORT_DIVISOR",
           "GrossOutlierWarning"]

#: the chi-square probability level of the tests of automatic estimation
AUTO_LEVEL = 0.99
#: planes of automatic estimation with fewer matches are dissolved
AUTO_MIN_POINTS = 8
#: ... and with fewer than N / AUTO_SUPPORT_DIVISOR of the N matches (0.2%: 8 up to N = 4000, 200 at 10^5)
AUTO_SUPPORT_DIVISOR = 500
#: the energy's cost per plane is label_cost * max(1, n / AUTO_COST_MATCHES) for n matches searched
AUTO_COST_MATCHES = 1000
#: with sigma="auto", planes and outliers are sought at max(sigma, AUTO_PLANE_SIGMA) px (see estimate)
AUTO_PLANE_SIGMA = 1.0
#: without a robust loss of the caller, the refinements at the measured noise (planes=False, and step 6
#: with "auto") use RobustLoss("cauchy", NOISE_CAUCHY * sigma)
NOISE_CAUCHY = 2.0
#: ... with this IRLS tolerance (weights settled to 0.01). In the last refinement of "auto": the F of 1e-6
#: at 9% of the time instead of 25% over the estimate without the loss, AdelaideRMF-H. With planes=False
#: (synthetic scenes of benchmarks/bench_raw.py, 30 seeds at 30 / 50 / 70% wrong matches): the F's error
#: (18), paired geometric mean 0.01 / 1e-6, 0.999 / 1.001 / 1.003, in 10-16% less time (10-20 IRLS
#: rounds of a Cauchy loss to 1e-6, 2-4 to 0.01)
NOISE_CAUCHY_TOLERANCE = 1e-2
#: the planar test (_no_parallax) calls parallax significant below this share of the detection's max_nfa: a
#: planar scene or a pure rotation called 3D gets an F fitted to wrong matches with no sign of it, a 3D
#: scene called planar says so (Status.HOMOGRAPHY_ONLY). Measured (benchmarks/results/planar_test.md: 120
#: random pure rotations with 10-79 wrong matches; 600 random translating scenes, 1-3 planes, 8-29 points off
#: them, up to 59 wrong): share 1, an F for 9 rotations; 0.1, for 1, and 9 more translating scenes (4 of
#: them with F errors of 2.5-13 sigma) come back as the homography alone (15 already did)
PARALLAX_NFA_SHARE = 0.1
#: refits of the last refinement without the matches that fail the leave-one-out test (_drop_influential)
DELETION_ROUNDS = 3
#: ... made only when the failing matches' Cook's distances add up to at least this (the estimate would
#: move by half its standard deviation or more); below it they are outliers and the estimate stays
DELETION_INFLUENCE = 0.25
#: a match on no plane is also an outlier when it holds alone more than this share of the estimate's
#: information along some direction (its leverage: the others cannot check it) and more than
#: LEVERAGE_FACTOR times the mean leverage of the matches on no plane (Hoaglin and Welsch's 2p/n rule, p =
#: the sum of their leverages: the parameters they determine), when they are more than LEVERAGE_SPARE
#: matches beyond p (Velleman and Welsch's n - p > 12: fewer than that, and every match is a leverage
#: point), and when leaving it out would move the estimate by DELETION_INFLUENCE or more (Cook's distance):
#: unchecked and decisive
LEVERAGE_MAX = 0.5
LEVERAGE_FACTOR = 2.0
LEVERAGE_SPARE = 12


class GrossOutlierWarning(UserWarning):
    """Labelled matches whose residuals are far beyond the chi-square bound at sigma (wrong matches?)."""


def estimate(x1, x2, labels, *, method: str = "joint", sigma="auto", parameterization: str = "reduced",
             initial=None, options=None, priors=None, robust=None, relief=0.0, detection=None, rng=None,
             planes: bool = True, K=None, K1=None, K2=None) -> TwoViewResult:
    """Estimate F and the homography H_k of every labelled plane from point matches.

    Args:
        x1, x2: (N, 2) pixel coordinates in views 1 and 2 (OpenCV's (N, 1, 2) and float32 accepted);
            row i of one matches row i of the other. A match repeated exactly (both points) counts as
            often as it appears; with labels a warning says so (its covariances are then too small).
            labels=None keeps the copies too, except in OpenCV's robust F and the noise estimate's
            planar check (copies of 4 wrong matches fit one homography exactly: the noise level fell to
            its floor). OpenCV's SIFT puts keypoints with different orientations at one position, and
            AdelaideRMF-H holds 604 such copies in its 19 scenes; estimating each distinct match once
            throughout gave F a better fit to its hand inliers (median Sampson distance 0.227 -> 0.208
            px, mean over scenes) but 5.94% misclassified against 5.38% (5 runs), the detection's
            settings having been chosen with the copies in.
        labels: (N,) integers: k >= 0 = on plane k (ids need not be contiguous), -1 = a correct match on no
            known plane (epipolar term), -2 = an outlier (a wrong match: excluded from the estimate; the
            result then has ``inliers`` False there and residuals for every match). ``None``: find
            outliers and planes from the matches (robust F, :func:`fhgraph.detect_planes`, joint
            refinement, re-assignment by model selection; see :mod:`fhgraph.api` for the steps and
            thresholds); the result's ``labels`` are then -2 for outliers, -1 for matches on no plane,
            and can be passed back in. When labelled matches have residuals far beyond the chi-square
            bound at sigma, :class:`GrossOutlierWarning` is emitted.
        method: "joint" (the paper's SIMU: cost (16) over e2, R, v_k), "separate" (its LM: F by
            Sampson LM on all points, each H_k by Sampson LM on its own points) or "linear" (its
            NORM: normalized 8-point F with rank 2 enforced, normalized DLT for each H_k).
        sigma: noise standard deviation in pixels (isotropic, per coordinate, both images);
            "auto" (the default): 1.0 px with labels given; with labels=None measured from the matches,
            planes and outliers sought at max(sigma, 1 px), each plane re-assigned at its own tolerance
            sigma^2 + tau_k^2, F refined on the matches within the measured noise (AdelaideRMF-H, one
            run: 5.32% misclassified against 5.19% at sigma 1 and 21.26% with "estimate",
            ``benchmarks/results/raw.md``; 5 runs, ``adelaide.md``: 5.42%, and the median Sampson
            distance of the hand inliers 0.211 px against 0.250 at sigma 1, 0.210 with "estimate"
            and MAGSAC's 0.273); or "estimate": the a posteriori sigma^2 = final_cost / dof
            with dof = N_off + 2 sum_k N_k - (7 + 3n) (joint); for "separate" each model gets its own,
            cost / (N - 7) for F (on all points) and cost / (2 N_k - 8) for H_k; ``result.sigma`` is then
            the joint or F value. With labels=None, "estimate" measures the noise level before any
            threshold is set (:func:`fhgraph.detection.robust_sigma`) and uses it for everything:
            the best F, but real planes that are not flat at that noise level split. Coordinates
            in other units (normalized, metric) need sigma in those units: matches that span fewer
            than 16 sigma (``fhgraph._checks.MIN_SPAN_SIGMAS``; with labels=None and "auto" or
            "estimate", fewer than 16 px) are refused with a ValueError.
        parameterization: "reduced" (eqs. 7, 9: 9 + 3n parameters) or "full" (eqs. 3, 4: 12 + 3n);
            only used by method="joint".
        initial: optional warm start: {"F": (3, 3), "H": {plane id: (3, 3)}} (either part may be
            missing; what is missing comes from the linear estimates), or a previous result.
        options: :class:`SolverOptions` or a dict of its field names.
        priors: optional list of priors (see :mod:`fhgraph.priors`), factors in the same graph.
        robust: optional :class:`fhgraph.RobustLoss` applied to each point's Sampson distance (IRLS);
            ``result.robust_cost`` is then sum_i rho(r_i) (pixels squared), reported apart. With
            labels=None and none given, the refinements at the measured noise (``planes=False``, and
            the last one with sigma="auto") use RobustLoss("cauchy", 2 sigma) (``NOISE_CAUCHY``).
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
        planes: False: F alone. With labels=None a robust F (wrong matches found, label -2, and
            excluded; no plane search); with labels, every label >= 0 is treated as -1 (-2 stays out).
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
    if isinstance(planes, (bool, np.bool_)):
        planes = bool(planes)
    else:
        raise TypeError(f"planes: expected True or False, got {type(planes).__name__}")
    default_sigma = isinstance(sigma, str) and sigma == "auto"
    if default_sigma:
        sigma = "auto" if labels is None else 1.0
    else:
        sigma = chk.check_sigma(sigma, allow_estimate=True)
    extent = chk.span(x1, x2)
    if labels is None and sigma in ("auto", "estimate") and 0 < extent < chk.MIN_SPAN_SIGMAS:
        # its robust F probes at 2 and 8 px and ("auto") seeks planes at 1 px or more: on coordinates
        # divided by 500, a synthetic scene gave no plane, a noise level 15x too high and F 24 px off, silently
        raise ValueError(f"x1, x2: the matches span at most {extent:.3g} units in either view: not pixel "
                         f"coordinates? labels=None with sigma={sigma!r} measures the noise from robust F "
                         "probes at 2 and 8 px (and with 'auto' seeks planes and outliers at 1 px or more); pass "
                         "pixel coordinates, or sigma as the noise level in the matches' units (normalized "
                         "coordinates of a camera of focal length f px: sigma = 1 / f)")
    if not isinstance(sigma, str):
        chk.check_noise_scale(x1, x2, sigma, what=" (the default 'auto' with labels given)" if default_sigma else "",
                              extent=extent)
    opts: SolverOptions = as_options(options)
    if K is not None and (K1 is not None or K2 is not None):
        raise ValueError("K, K1, K2: give K (both views) or K1 and K2, not both")
    if (K1 is None) != (K2 is None):
        raise ValueError("K1, K2: give both intrinsics (or K for both views)")
    if K is not None:  # checked here, so that an error names K (the calibrated model checks K1, K2)
        K = chk.check_intrinsics(K, "K")
    calib = {"K1": K, "K2": K} if K is not None else {"K1": K1, "K2": K2}
    if labels is None:
        if isinstance(relief, dict):
            raise ValueError("relief: a dict plane id -> pixels needs labels; with labels=None pass a number or "
                             "'estimate'")
        return _estimate_auto(x1, x2, method=method, sigma=sigma, parameterization=parameterization,
                              initial=initial, options=opts, priors=priors, robust=robust, relief=relief,
                              detection=detection, rng=chk.as_rng(0 if rng is None else rng), planes=planes,
                              calib=calib)
    if detection is not None:
        raise ValueError("detection: only used with labels=None (automatic plane and outlier detection)")
    if rng is not None:
        raise ValueError("rng: only used with labels=None (the plane detection is random; with labels given "
                         "the estimate is deterministic)")
    labels = chk.check_labels(labels, len(x1))
    if not planes:
        labels = np.where(labels == OUTLIER, OUTLIER, -1)
    keep = labels != OUTLIER
    if not keep.any():
        raise ValueError(f"labels: all {len(labels)} matches are labelled {OUTLIER} (outliers, excluded): nothing is "
                         "left to estimate from; label the inliers -1 (on no plane) or with plane ids, or pass "
                         "labels=None to find them")
    if keep.all():
        r = estimate_labelled(x1, x2, labels, method=method, sigma=sigma, parameterization=parameterization,
                              initial=initial, options=opts, priors=priors, robust=robust, relief=relief, **calib)
    else:  # matches labelled as outliers take no part
        r = estimate_labelled(x1[keep], x2[keep], labels[keep], method=method, sigma=sigma,
                              parameterization=parameterization, initial=initial, options=opts, priors=priors,
                              robust=robust, relief=relief, **calib)
        r = _rotation_auto(r, x1, x2, labels, keep, calib) if r.F is None else _full_result(r, x1, x2, labels, keep)
    if robust is None:  # a robust loss is there for such matches
        _warn_gross_outliers(r, keep)
    repeats = int(keep.sum()) - len(distinct_matches(x1[keep], x2[keep]))
    if repeats:
        warnings.warn(f"x1, x2: {repeats} of {int(keep.sum())} matches repeat another exactly (both points): each "
                      "copy counts as one more observation, so the estimate weights them more and its "
                      "covariances are too small; drop the copies (e.g. with np.unique(np.column_stack([x1, x2]), "
                      "axis=0, return_index=True))", UserWarning, stacklevel=2)
    return r


#: by degrees of freedom, 1 / sqrt of 3 x the 99.99% chi-square bound of a match's squared Sampson distance
#: over sigma^2 (a residual is compared as res / sqrt(bound) > sigma: squaring res / sigma overflowed for a
#: sigma of 1e-300)
_GROSS_INV_ROOT = {d: 1.0 / math.sqrt(3.0 * chi2_quantile(0.9999, d)) for d in (1, 2)}


def _warn_gross_outliers(r, keep) -> None:
    """Warn (GrossOutlierWarning) when labelled matches have residuals far beyond chi-square at sigma:
    more than 1% of them, or at least 3, above 3 times the 99.99% bound of their term (chi2_2 for plane
    points, chi2_1 for the rest), at the result's sigma."""
    res, lab = r.residuals[keep], r.labels[keep]
    if len(res) == 0 or not np.isfinite(r.sigma):
        return
    count = int(np.count_nonzero(res * np.where(lab >= 0, _GROSS_INV_ROOT[2], _GROSS_INV_ROOT[1]) > r.sigma))
    if count >= max(3, 0.01 * len(res)):
        warnings.warn(f"{count} of {len(res)} labelled matches have residuals beyond 3x the 99.99% chi-square "
                      f"bound at sigma = {r.sigma:.3g} px (largest {res.max():.3g} px): gross outliers? Label them "
                      f"{OUTLIER} (excluded), or pass labels=None to find them", GrossOutlierWarning, stacklevel=3)


def _min_support(n: int) -> int:
    """The smallest plane of automatic estimation among n matches: max(AUTO_MIN_POINTS, ceil(n / 500))."""
    return max(AUTO_MIN_POINTS, -(-n // AUTO_SUPPORT_DIVISOR))


def _estimate_auto(x1, x2, *, method, sigma, parameterization, initial, options, priors, robust, relief, detection,
                   rng, planes=True, calib=None):
    """labels=None: detection + refinement + re-assignment; full-length labels and inliers."""
    calib = calib or {}
    if initial is not None:
        raise ValueError("initial: not supported with labels=None")
    if method == "linear" and robust is not None:
        raise ValueError("robust: the linear method takes no robust loss; use method='joint' or 'separate'")
    opts = as_options(detection, PlaneDetectionOptions, "detection")
    n = len(x1)
    auto = sigma == "auto"
    if n < 8 and sigma != "estimate":
        raise DegenerateError(f"x1, x2: {n} matches; automatic estimation needs at least 8 to find F "
                              "robustly (label the planes yourself, or use fhgraph.estimate_homography)")
    F_noise = None
    if sigma in ("auto", "estimate"):  # from the matches themselves, before any threshold is set
        sigma, F_noise = robust_sigma(x1, x2, detection=opts, return_F=True)  # refuses fewer than 8 matches itself
    # "auto": planes and outliers are sought at a tolerance of at least 1 px (real planes have relief,
    # real keypoints heavier tails than a Gaussian), F is refined on the matches within the measured noise
    sigma_P = max(sigma, AUTO_PLANE_SIGMA) if auto else sigma
    level, min_points = AUTO_LEVEL, _min_support(n)
    t_F, t_H = inlier_thresholds(sigma_P, level)
    rule, rounds = opts.assignment, opts.reassignment_rounds
    if rule == "energy" and n > opts.max_matches:  # alpha-expansion over all N matches is not linear
        rule = "chi2"
    F = robust_F(x1, x2, t_F, 0.999, opts, refine_F)
    if F is None:
        raise DegenerateError("no epipole can be found: robust F estimation found no consistent set of 8 or more "
                              "matches (all matches on one plane? use fhgraph.estimate_homography)")
    inl = sampson_F(F, x1, x2) < t_F
    if not planes:  # F alone, refined on the matches within the epipolar bound of the noise
        # under the robust F found at that noise ("auto": the one it was measured from, as in step 6)
        F_sel = F_noise if auto and sigma_P > sigma else F
        inl &= sampson_F(F_sel, x1, x2) < inlier_thresholds(sigma, level)[0]
        if inl.sum() < 8:
            raise DegenerateError(f"only {int(inl.sum())} matches are within the epipolar bound of sigma = "
                                  f"{sigma:.3g} px; F needs at least 8")
        onH = _dominant_homography(x1, x2, inl, t_H)
        if onH is not None and _no_parallax(x1, x2, onH, F, t_F, t_H, opts, min_points) is not None:
            return _one_homography(x1, x2, onH, method=method, sigma=sigma, parameterization=parameterization,
                                   options=options, priors=priors, robust=robust, relief=0.0, calib=calib,
                                   t_H=t_H, plane=False)
        if robust is None and method != "linear":  # a wrong match near its epipolar line pulls least squares
            robust = RobustLoss("cauchy", NOISE_CAUCHY * sigma, tolerance=NOISE_CAUCHY_TOLERANCE)
        off = np.full(int(inl.sum()), -1)
        r = estimate_labelled(x1[inl], x2[inl], off, method=method, sigma=sigma,
                              parameterization=parameterization, options=options, priors=priors, robust=robust,
                              initial=None if method == "linear" else {"F": F_sel}, **calib)
        if method != "linear" and r.F is not None:
            r, kept = _drop_influential(r, x1[inl], x2[inl], off, level, method=method,
                                        sigma=sigma, parameterization=parameterization, options=options,
                                        priors=priors, robust=robust, relief=0.0, calib=calib)
            inl[np.flatnonzero(inl)[~kept]] = False
        labels = np.where(inl, -1, OUTLIER)
        # with K, the calibrated estimate can find a pure rotation (no F)
        return _rotation_auto(r, x1, x2, labels, inl, calib) if r.F is None else _full_result(r, x1, x2, labels, inl)
    # the plane search sees at most opts.max_matches matches (a stratified subsample); the
    # re-assignment below labels all of them
    sub = np.zeros(n, bool)
    sub[stratified_subsample(x1, opts.max_matches, rng)] = True
    # the cost of a plane grows with the number of matches searched: at a fixed cost, the chance
    # alignments of dense points off the planes (and along their meeting lines) pay for planes of their own
    n_sub = int(sub.sum())
    opts = replace(opts, label_cost=opts.label_cost * max(1.0, n_sub / AUTO_COST_MATCHES))
    found = detect_planes(x1[sub], x2[sub], sigma=sigma_P, F=F, min_points=_min_support(n_sub),
                          level=level, rng=rng, options=opts, noise=sigma)
    labels = np.full(n, -1)
    labels[sub] = found
    use = inl & sub
    checked, _ = verify_labels(x1[use], x2[use], labels[use], sigma=sigma_P, level=level)
    labels = np.full(n, -1)
    labels[use] = checked
    found_ids = np.unique(checked[checked >= 0])
    if len(found_ids) == 1:  # one plane: is there parallax off it, or only wrong matches?
        near = _no_parallax(x1[sub], x2[sub], use[sub] & (labels[sub] == found_ids[0]), F, t_F, t_H, opts,
                            _min_support(n_sub))
        if near is not None:
            onH = np.zeros(n, bool)
            onH[np.flatnonzero(sub)] = near  # _one_homography refits H on them, then takes every match within t_H
            return _one_homography(x1, x2, onH, method=method, sigma=sigma, parameterization=parameterization,
                                   options=options, priors=priors, robust=robust, relief=relief, calib=calib,
                                   t_H=t_H)
    graph = None
    if rule == "energy":
        graph = neighbour_graph(np.column_stack([x1, x2]), opts.neighbours, opts.smoothness)
    best, best_total, H_prev, tested = None, np.inf, {}, False
    if not sub.all():  # the planes of the subsample, refined on it, label every match first
        r = estimate_labelled(x1[use], x2[use], labels[use], method=method, sigma=sigma,
                              parameterization=parameterization, options=options, priors=priors, robust=robust,
                              initial=None if method == "linear" else {"F": F}, relief=relief, **calib)
        tested = True
        if r.F is None:  # calibrated, a pure rotation: no epipolar geometry to re-assign by
            return _rotation_matches(r, x1, x2, labels, use, t_H, method=method, sigma=sigma,
                                     parameterization=parameterization, options=options, priors=priors,
                                     robust=robust, calib=calib)
        plane_sigma = None
        if auto:
            tau = plane_tolerances(r.H, x1, x2, labels, sigma)
            plane_sigma = {k: float(np.sqrt(sigma**2 + t**2)) for k, t in tau.items()}
        labels, use, _ = assignment_scores(r.F, r.H, x1, x2, sigma, t_F, t_H, "chi2", plane_sigma)
        F, H_prev = r.F, dict(r.H)
    for _ in range(rounds):
        for k in np.unique(labels[labels >= 0]):
            if np.sum(labels == k) < AUTO_MIN_POINTS:
                labels[labels == k] = -1
        warm = None
        if method != "linear":  # from the current F and H (no 8-point F or DLT on all the matches again)
            warm = {"F": enforce_rank2(F),  # an F fitted to a few matches can be nearly rank 1
                    "H": {int(k): H_prev[k] if k in H_prev else dlt_fit(x1[labels == k], x2[labels == k])
                          for k in np.unique(labels[use & (labels >= 0)])}}
        try:
            if not np.any(use & (labels >= 0)) and use.sum() < 8:  # the labelled path would refuse them
                raise DegenerateError(f"only {int(use.sum())} matches are left on no plane and none on a plane "
                                      "after re-assignment; F needs at least 8")
            r = estimate_labelled(x1[use], x2[use], labels[use], method=method, sigma=sigma,
                                  parameterization=parameterization, options=options, priors=priors, robust=robust,
                                  initial=warm, relief=relief, degeneracy_test=not tested, **calib)
            tested = True  # the matches of the later rounds are the same scene: one planar test is enough
            if r.F is None:  # calibrated, a pure rotation: no epipolar geometry to re-assign by
                return _rotation_matches(r, x1, x2, labels, use, t_H, method=method, sigma=sigma,
                                         parameterization=parameterization, options=options, priors=priors,
                                         robust=robust, calib=calib)
        except DegenerateError:
            if best is not None:
                break
            ids = np.unique(labels[use & (labels >= 0)])
            if len(ids) == 1 and np.sum(use & (labels < 0)) < 2:  # the re-assignment left one plane and no
                # parallax off it (F is not determined): as when the planar test finds none
                return _one_homography(x1, x2, use & (labels == ids[0]), method=method, sigma=sigma,
                                       parameterization=parameterization, options=options, priors=priors,
                                       robust=robust, relief=relief, calib=calib, t_H=t_H)
            raise
        plane_sigma = None
        if auto:  # each plane's own tolerance: sigma^2 + tau_k^2, its relief measured from its matches
            tau = plane_tolerances(r.H, x1, x2, labels, sigma)
            plane_sigma = {k: float(np.sqrt(sigma**2 + t**2)) for k, t in tau.items()}
        new_labels, new_inl, total = assignment_scores(r.F, r.H, x1, x2, sigma, t_F, t_H,
                                                       "chi2" if rule == "energy" else rule, plane_sigma)
        if rule == "energy":
            new_labels = energy_assignment(x1, x2, r.F, r.H, labels, sigma=sigma, level=level, options=opts, rng=rng,
                                           graph=graph, plane_sigma=plane_sigma)
        for k in np.unique(new_labels[new_labels >= 0]):  # the minimum support of N matches
            if np.sum(new_labels == k) < min_points:
                new_labels[new_labels == k] = -1
        if total >= best_total:
            break
        best, best_total, best_sets = r, total, (labels.copy(), use.copy())
        F, H_prev = r.F, dict(r.H)
        if np.array_equal(new_labels, labels) and np.array_equal(new_inl, use):
            break
        labels, use = new_labels, new_inl
    labels, use = best_sets
    if auto:  # F and H refined at the measured noise (step 6)
        best, dropped = _refine_at_noise(best, F_noise, x1, x2, labels, use, sigma, level, opts, rng, method=method,
                                parameterization=parameterization, options=options, priors=priors, robust=robust,
                                relief=relief, calib=calib)
        use = use & ~(dropped & (labels < 0))  # a plane's match beyond its flat core keeps its label
    elif method != "linear" and best.F is not None:  # step 7 on the last refinement's own matches and labels
        best, kept = _drop_influential(best, x1[use], x2[use], labels[use], level, method=method, sigma=sigma,
                                       parameterization=parameterization, options=options, priors=priors,
                                       robust=robust, relief=relief, calib=calib)
        use[np.flatnonzero(use)[~kept]] = False
    return _full_result(best, x1, x2, np.where(use, labels, OUTLIER), use)


def _refine_at_noise(best, F_noise, x1, x2, labels, use, sigma, level, opts, rng, *, method, parameterization,
                     options, priors, robust, relief, calib):
    """Step 6 of automatic estimation with sigma="auto": F and the H_k refined at the measured noise.

    The matches are the inliers within the epipolar bound of the noise, sigma^2 chi2_1(level), under
    the robust F the noise was measured from (``F_noise``, found at that bound; the F of step 5 was
    found at the plane-search tolerance, and its errors select a worse set on real matches); each
    plane takes part with its flat core at the noise (:func:`fhgraph.detection.plane_cores`), its
    other matches by their epipolar term; without a robust loss of the caller, with
    RobustLoss("cauchy", ``NOISE_CAUCHY`` sigma), as ``planes=False`` (a wrong match near its
    epipolar line, and the heavier tails of real keypoints' errors, pull least squares). The labels
    returned by ``estimate`` stay those of step 5 (the planes at their search tolerance). ``best``:
    the result of step 5.
    """
    t_F = inlier_thresholds(sigma, level)[0]
    dropped = np.zeros(len(x1), bool)  # the matches the leave-one-out test drops (none unless it runs)
    tight = use & (sampson_F(F_noise, x1, x2) < t_F)
    for k in np.unique(labels[use & (labels >= 0)]):  # a plane with too few of them keeps all its matches
        if np.sum(tight & (labels == k)) < AUTO_MIN_POINTS:
            tight |= use & (labels == k)
    if tight.sum() < 8:  # too few within the noise's bound to refine F on (the search's matches stand)
        return best, dropped
    est = plane_cores(F_noise, x1[tight], x2[tight], labels[tight], sigma=sigma, level=level, options=opts, rng=rng)
    if robust is None and method != "linear":  # as for planes=False; IRLS until no weight moves by 0.01
        robust = RobustLoss("cauchy", NOISE_CAUCHY * sigma, tolerance=NOISE_CAUCHY_TOLERANCE)
    try:
        r = estimate_labelled(x1[tight], x2[tight], est, method=method, sigma=sigma,
                              parameterization=parameterization, options=options, priors=priors, robust=robust,
                              initial=None if method == "linear" else {"F": F_noise}, relief=relief,
                              degeneracy_test=False, **calib)
    except DegenerateError:
        return best, dropped
    if r.F is None:
        return best, dropped
    if method == "linear":
        return r, dropped
    r, kept = _drop_influential(r, x1[tight], x2[tight], est, level, method=method, sigma=sigma,
                                parameterization=parameterization, options=options, priors=priors, robust=robust,
                                relief=relief, calib=calib)
    dropped[np.flatnonzero(tight)[~kept]] = True
    return r, dropped


def _drop_influential(r, x1, x2, labels, level, *, method, sigma, parameterization, options, priors, robust, relief,
                      calib):
    """The last refinement of automatic estimation without the matches on no plane that fail the
    leave-one-out test (:func:`fhgraph.uncertainty.deletion_statistics` above the chi2_1 bound at
    ``level``), refitted until none fails (at most ``DELETION_ROUNDS`` refits): a wrong match where the
    other matches constrain F weakly (beyond them, near the edge of the image) pulls the estimate onto
    itself and passes the usual test. (Plane points are not tested: real planes' relief fails the
    flat model's test, and a plane's two rows hold a wrong match off it.) When the failing matches'
    Cook's distances add up to less than ``DELETION_INFLUENCE`` they become outliers without a refit
    (the estimate would move by less than half its standard deviation).
    Returns (the result, (n,) bool: the matches kept)."""
    keep = np.ones(len(x1), bool)
    labels = np.asarray(labels)
    for _ in range(DELETION_ROUNDS):
        off = np.flatnonzero(keep & (labels < 0))
        if not len(off):
            break
        try:
            stat, _, cook, lev = deletion_statistics(r, x1[off], x2[off], labels[off], robust, return_leverage=True)
        except (ValueError, np.linalg.LinAlgError):  # no covariance at this estimate: keep it as it is
            break
        bad = stat > chi2_quantile(level, 1)
        if len(lev) - lev.sum() > LEVERAGE_SPARE:
            bad |= (lev > max(LEVERAGE_MAX, LEVERAGE_FACTOR * lev.mean())) & (cook >= DELETION_INFLUENCE)
        if not bad.any():
            break
        trial = keep.copy()
        trial[off[bad]] = False
        if trial.sum() < 8:
            break
        if cook[bad].sum() < DELETION_INFLUENCE:  # leaving them out would not move the estimate: no refit
            keep = trial
            break
        try:
            r2 = estimate_labelled(x1[trial], x2[trial], labels[trial], method=method, sigma=sigma,
                                   parameterization=parameterization, options=options, priors=priors, robust=robust,
                                   initial={"F": r.F, "H": {int(k): r.H[k] for k in np.unique(labels[labels >= 0])}},
                                   relief=relief, degeneracy_test=False, **calib)
        except DegenerateError:
            break
        if r2.F is None:
            break
        r, keep = r2, trial
    return r, keep


#: planes=False looks for one homography that holds at least this share of the F inliers: OpenCV's RANSAC
#: gets the iterations that find one with confidence 0.999 (457; it stops sooner when a larger share
#: shows). One that holds less leaves most of the inliers off it, where they show parallax: the scene is
#: not one homography, whichever plane is returned. (With OpenCV's 2000 the search took a quarter of
#: planes=False's time at 500 matches, 30% of them wrong, 3 planes of 88: 20 of 85 ms in a profiled run;
#: 4 ms with these.)
DOMINANT_SHARE = 0.35
_DOMINANT_ITERATIONS = math.ceil(math.log(1.0 - 0.999) / math.log(1.0 - DOMINANT_SHARE**4))


def _dominant_homography(x1, x2, inl, t_H):
    """The matches (all N) within the homography test t_H (pixels^2) of the homography of most of the
    F inliers ``inl`` (OpenCV RANSAC for a homography holding DOMINANT_SHARE of them or more, refitted by
    DLT on its inliers), or None."""
    import cv2

    if inl.sum() < 8:
        return None
    H, _ = cv2.findHomography(x1[inl], x2[inl], cv2.RANSAC, float(np.sqrt(t_H)), maxIters=_DOMINANT_ITERATIONS,
                              confidence=0.999)
    if H is None:
        return None
    on = inl & (sampson_H(H, x1, x2) < t_H)
    if on.sum() < 8:
        return None
    on = sampson_H(dlt_fit(x1[on], x2[on]), x1, x2) < t_H
    return on if on.sum() >= 8 else None  # the refit can keep fewer (seen: 8 under OpenCV's H, 5 under the DLT)


def _no_parallax(x1, x2, on, F, t_F, t_H, opts, min_points):
    """None when the matches off the homography of the matches ``on`` show parallax: at least
    ``min_points`` of them (what a plane needs) on the epipolar lines of one F = [e2]x H, and more than
    chance puts there (the a-contrario test of :func:`fhgraph.detection.parallax.parallax_log10_nfa` at
    ``PARALLAX_NFA_SHARE`` of the detection's ``max_nfa``; the epipole of the robust F among the
    hypotheses). Otherwise the (N,) matches within t_H of that homography: one homography, the other
    matches wrong."""
    H = dlt_fit(x1[on], x2[on])
    near = sampson_H(H, x1, x2) < t_H
    nfa, par = parallax_log10_nfa(H, x1[~near], x2[~near], t_F, np.random.default_rng(0),
                                  epipoles=left_null_vector(F))  # F^T e2 = 0
    significant = nfa <= math.log10(PARALLAX_NFA_SHARE * (opts.max_nfa if opts.max_nfa is not None else 1.0))
    return None if significant and par.sum() >= min_points else near


def _one_homography(x1, x2, on, *, method, sigma, parameterization, options, priors, robust, relief, calib, t_H,
                    plane=True):
    """One homography holds the matches ``on`` and the matches off it show no parallax (:func:`_no_parallax`):
    they cannot be told from wrong matches, which the freedom of F fits (F = [e2]x H fits any 2 matches
    off the homography exactly). Without intrinsics: the homography alone (Status.HOMOGRAPHY_ONLY, F
    None). With K1, K2: the calibrated estimate of the homography's matches: a pure rotation
    (Status.ROTATION_ONLY) or one plane (Status.PLANAR_AMBIGUOUS). The matches off the homography are
    outliers (-2) either way."""
    H = dlt_fit(x1[on], x2[on])
    on = sampson_H(H, x1, x2) < t_H
    if on.sum() < 4:
        raise DegenerateError(f"the matches that seemed to fit one homography do not determine one (its refit "
                              f"explains {int(on.sum())} of them), and F is not determined either")
    n_off = int(len(x1) - on.sum())
    if calib.get("K1") is None:
        if priors or robust is not None:
            raise DegenerateError(f"{int(on.sum())} of {len(x1)} matches fit one homography and the {n_off} other(s) "
                                  "show no parallax: F is not determined (a planar scene or a pure rotation), "
                                  "so the priors or the robust loss of an F estimate do not apply; use "
                                  "fhgraph.estimate_homography on the homography's matches")
        h = estimate_homography(x1[on], x2[on], method="linear" if method == "linear" else "lm",
                                sigma=sigma, initial=H, options=options)
        residuals = np.sqrt(sampson_H(h.H, x1, x2))
        return TwoViewResult(
            F=None, H={0: h.H}, e2=None, labels=np.where(on, 0, OUTLIER), inliers=on, residuals=residuals,
            status=Status.HOMOGRAPHY_ONLY, iterations=h.iterations, initial_cost=h.initial_cost,
            final_cost=h.final_cost, cost_history=list(h.cost_history), method=method,
            parameterization=parameterization, sigma=h.sigma, _state=h._state)
    labels = np.where(on, 0 if plane else NO_PLANE, OUTLIER)
    r = estimate_labelled(x1[on], x2[on], labels[on], method=method, sigma=sigma, parameterization=parameterization,
                          options=options, priors=priors, robust=robust, relief=relief, **calib)
    return _rotation_auto(r, x1, x2, labels, on, calib) if r.F is None else _full_result(r, x1, x2, labels, on)


def _full_result(r, x1, x2, labels, inliers):
    """The result r of the refinement on the inliers, with labels, inliers and residuals of all matches."""
    ids = sorted(r.H)
    residuals, _ = cost_terms(r.F, [r.H[k] for k in ids], ids, x1, x2, np.maximum(labels, -1))
    return replace(r, labels=labels, inliers=inliers, residuals=residuals)


def _rotation_matches(r, x1, x2, labels, use, t_H, *, method, sigma, parameterization, options, priors, robust,
                      calib):
    """A pure rotation found in the re-assignment rounds (``r``, refined on the labelled inliers ``use``,
    which can hold wrong matches that F let through): the rotation refitted on the matches its infinite
    homography K2 R K1^-1 explains within t_H (pixels^2; :func:`_one_homography`, which decides again
    between a rotation and a plane on them), the others outliers. With fewer than 8 such matches, ``r``
    as it is. (On a pure rotation with 50 wrong matches among 200, the fit on the labelled inliers was
    0.29 degrees off, the refit 0.05.)"""
    K1, K2 = (np.asarray(calib[k], dtype=float) for k in ("K1", "K2"))
    on = sampson_H(K2 @ r.R @ np.linalg.inv(K1), x1, x2) < t_H
    if on.sum() < 8:
        return _rotation_auto(r, x1, x2, labels, use, calib)
    try:
        return _one_homography(x1, x2, on, method=method, sigma=sigma, parameterization=parameterization,
                               options=options, priors=priors, robust=robust, relief=0.0, calib=calib, t_H=t_H,
                               plane=False)
    except DegenerateError:
        return _rotation_auto(r, x1, x2, labels, use, calib)


def _rotation_auto(r, x1, x2, labels, inl, calib):
    """A rotation-only result (no F) on the inliers ``inl``, as full-length labels (the others -2,
    outliers) and inliers; every residual is the Sampson distance (15) to the infinite homography
    K2 R K1^-1."""
    full = np.full(len(x1), OUTLIER)
    full[inl] = labels[inl]
    K1, K2 = (np.asarray(calib[k], dtype=float) for k in ("K1", "K2"))
    res = np.sqrt(sampson_H(K2 @ r.R @ np.linalg.inv(K1), x1, x2))
    return replace(r, labels=full, inliers=inl.copy(), residuals=res)
