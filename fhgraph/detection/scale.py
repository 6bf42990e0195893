"""The noise level of raw matches (``sigma="estimate"``) and the model-selection scores of matches.

* :func:`robust_sigma` - sigma (pixels) from the Sampson distances to a robust F, or from a
  homography when the scene looks planar;
* :func:`assignment_scores` - the chi2 / GRIC labels and total score of all matches under F and H.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..errors import DegenerateError
from ..geometry import sampson_F, sampson_H
from ..options import as_options
from .options import PlaneDetectionOptions
from .robust_f import robust_F
from .subsample import distinct_matches, stratified_subsample
from .thresholds import inlier_thresholds

__all__ = ["assignment_scores", "robust_sigma"]


#: the noise levels (pixels) a robust F is first sought at by :func:`robust_sigma`, in turn
_SIGMA_PROBES = (2.0, 8.0)
#: most OpenCV iterations of the robust F that the noise level is measured from (AdelaideRMF-H, 1 run:
#: 3000 and 10000 give the same mean misclassification, 5.31%, at 97 and 103 ms per scene)
_SIGMA_ITER = 3000


def robust_sigma(x1, x2, *, level: float = 0.99, detection=None, refine_F=None, return_F: bool = False):
    """The noise level (pixels per coordinate) of raw matches, for ``sigma="estimate"`` with
    ``labels=None``: the scale of the signed Sampson distances to a robust F.

    A robust F (``USAC_ACCURATE`` alone when ``F_method`` is "adaptive", at most 3000 iterations:
    a scale is measured, not the F) at a generous noise level (2 px, then 8 px if too few matches agree) gives signed
    Sampson distances r_i, about N(0, sigma^2) for the matches it explains. sigma is then the robust
    scale 1.4826 median |r_i| over the matches within 3 sigma, iterated from the probe level to its
    fixed point (wrong matches lie far outside and drop out); at most 20 rounds, at least 1e-3 px.
    Then the same once more with a robust F found at the threshold of that sigma. When the scene
    looks planar (:func:`_planar_scale`: the dominant homography's errors are noise, not parallax,
    and it explains 90% of what F explains), sigma comes from the homography's Sampson errors.

    Args:
        x1, x2: (N, 2) pixel coordinates in views 1 and 2, N >= 8.
        level: probability, in (0, 1), of the inlier bounds.
        detection: :class:`PlaneDetectionOptions` (or a dict) for the robust F.
        refine_F: the refinement of the robust F (see :func:`fhgraph.detection.robust_F`); None: OpenCV's
            F. ``fhgraph.estimate(sigma="estimate")`` uses :func:`fhgraph.front_end.robust_sigma`,
            which passes the Sampson LM.
        return_F: also return the robust F the scale was measured from (found at the threshold of
            that scale: the noise-level robust F of ``fhgraph.estimate``'s last step with "auto").

    Returns:
        sigma in pixels, or (sigma, F) with ``return_F``. Raises :class:`fhgraph.DegenerateError`
        when no robust F is found.
    """
    opts = as_options(detection, PlaneDetectionOptions)
    if opts.F_method == "adaptive":  # the scale of the inliers needs no second opinion on F
        opts = replace(opts, F_method="accurate")
    opts = replace(opts, F_max_iterations=min(opts.F_max_iterations, _SIGMA_ITER))  # a scale, not the F
    if len(x1) < 8:
        raise DegenerateError(f"x1, x2: {len(x1)} matches; sigma='estimate' needs at least 8 to find F robustly "
                              "(pass sigma in pixels and label the planes yourself, or use "
                              "fhgraph.estimate_homography)")

    def scale(F, s):  # the fixed point of s = 1.4826 median |r| over |r| < 3 s, from s
        return _fixed_scale(sampson_F(F, x1, x2), s, 9.0, lambda m: 1.4826 * math.sqrt(m))

    for probe in _SIGMA_PROBES:
        F = robust_F(x1, x2, inlier_thresholds(probe, level)[0], 0.999, opts, refine_F)
        s = None if F is None else scale(F, probe)
        if s is None:
            continue
        # the probe's F was refined on every match within its generous bound, wrong ones near their
        # epipolar lines included: once more at the scale found, which such matches no longer bias
        F2 = robust_F(x1, x2, inlier_thresholds(s, level)[0], 0.999, opts, refine_F)
        s2 = None if F2 is None else scale(F2, s)
        F, s = (F2, s2) if s2 is not None else (F, s)
        s = _planar_scale(x1, x2, F, s, probe, level) or s
        return (s, F) if return_F else s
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
    sigma_H. Each distinct match counts once here: copies of 4 matches (both points repeated exactly)
    fit one homography exactly, and 6 wrong matches repeated 16 times among 500 made sigma_H, so the
    noise level, the 1e-3 px floor."""
    import cv2

    keep = distinct_matches(x1, x2)
    x1, x2 = x1[keep], x2[keep]
    sub = stratified_subsample(x1, PlaneDetectionOptions().F_max_matches, np.random.default_rng(0))
    try:
        H, _ = cv2.findHomography(x1[sub].astype(np.float64), x2[sub].astype(np.float64), cv2.USAC_MAGSAC,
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


_LN4 = math.log(4.0)


def assignment_scores(F, H: dict, x1, x2, sigma, t_F, t_H, rule="gric", plane_sigma=None):
    """(labels, inliers, total score) of all matches under F and the planes' H (dict id -> (3, 3)).

    The per-match scores of model selection (``PlaneDetectionOptions.assignment``): under rule "gric"
    a match goes to the plane or to "no plane" of least GRIC score (Torr 1998), S_H,k / sigma^2 +
    2 ln 4 for a plane whose chi-square test S_H,k <= t_H passes, S_F / sigma^2 + 3 ln 4 for no plane;
    under "chi2" to the best plane whose test passes, else to no plane. Matches failing the epipolar
    test (S_F >= t_F) are outliers (label -1, inliers False) at the fixed cost t_F / sigma^2 + 3 ln 4.
    The total score sums them. x1, x2 (N, 2) pixels; sigma pixels; t_F, t_H pixels^2. ``plane_sigma``:
    optional dict plane id -> sigma_k = sqrt(sigma^2 + tau_k^2), the tolerance of that plane: its
    scores are S_H,k / sigma_k^2 and its test S_H,k <= t_H sigma_k^2 / sigma^2. With t_H computed at
    the plane-search tolerance sigma_P (``fhgraph.api``: max(sigma, 1 px)) that is sigma_k^2 chi2_2
    scaled by (sigma_P / sigma)^2: the search's tolerance stretched by the plane's relief. (The
    plainer sigma_k^2 chi2_2 was measured worse: AdelaideRMF-H 5.66% misclassified against 5.34%,
    ``bench_adelaide.py --quick``.)
    """
    n = len(x1)
    sF = sampson_F(F, x1, x2) / sigma**2
    inl = sF * sigma**2 < t_F
    best = sF + 3 * _LN4
    lab = np.full(n, -1)
    c2 = t_H / sigma**2
    for k, Hk in H.items():
        s_k = sigma if plane_sigma is None else plane_sigma.get(k, sigma)
        sH = sampson_H(Hk, x1, x2) / s_k**2
        if rule == "gric":
            cand = inl & (sH <= c2) & (sH + 2 * _LN4 < best)
        else:  # chi2: any plane whose test passes beats "no plane"; the best such plane wins
            cand = inl & (sH <= c2) & ((lab < 0) | (sH + 2 * _LN4 < best))
        lab[cand] = k
        best = np.where(cand, sH + 2 * _LN4, best)
    out_cost = t_F / sigma**2 + 3 * _LN4
    total = float(np.sum(np.where(inl, best, out_cost)))
    return lab, inl, total
