"""The label conventions of automatic estimation, each plane's own tolerance (its relief) and its flat core.

Labels: k >= 0 = on plane k, -1 (:data:`NO_PLANE`) = a correct match on no plane (the epipolar term),
-2 (:data:`OUTLIER`) = a wrong match (fails the epipolar test; takes no part in the estimate). Labels
returned by ``fhgraph.estimate(labels=None)`` can be passed back in: -2 is excluded there (and each
plane then takes part with all its matches, where the automatic estimate with sigma="auto" took it by
its flat core at the measured noise, :func:`plane_cores`; the two F differ by that).
"""

from __future__ import annotations

import math

import numpy as np

from .. import _checks as chk
from ..geometry import sampson_H
from ..options import as_options
from .compatible import common_frame
from .options import PlaneDetectionOptions
from .ransac import PlaneSearch
from .thresholds import inlier_thresholds

__all__ = ["NO_PLANE", "OUTLIER", "plane_cores", "plane_tolerances"]

#: label of a correct match on no plane
NO_PLANE = -1
#: label of a wrong match (an outlier of the epipolar geometry), excluded from every estimate
OUTLIER = -2


def plane_tolerances(H: dict, x1, x2, labels, sigma: float) -> dict:
    """Each plane's relief tau_k (pixels): the robust excess of its homography errors over the noise.

    For the matches of plane k, S_H,k / (sigma^2 + tau_k^2) is about chi-square with 2 degrees of
    freedom (Sampson error (15)), whose median is 2 ln 2; so sigma_k^2 = median(S_H,k) / (2 ln 2) and
    tau_k = sqrt(max(sigma_k^2 - sigma^2, 0)): 0 for a plane flat within the noise, the RMS
    deviation from the plane (at the scale of the image, along both coordinates) for a facade with
    relief. A plane's re-assignment tolerance is then sigma^2 + tau_k^2 (``fhgraph.estimate``).
    This is the one place the tolerance comes from: a relief model of the refinement can replace it.

    Args:
        H: dict plane id -> (3, 3) homography in pixels (x2 ~ H x1).
        x1, x2: (N, 2) pixel coordinates; labels: (N,) ints (plane ids, -1, -2).
        sigma: the matches' noise, pixels (per coordinate).

    Returns:
        dict plane id -> tau_k in pixels (0.0 for a plane with fewer than 4 matches).
    """
    out = {}
    for k, Hk in H.items():
        m = labels == k
        if m.sum() < 4:
            out[k] = 0.0
            continue
        s2 = float(np.median(sampson_H(Hk, x1[m], x2[m]))) / (2.0 * math.log(2.0))
        out[k] = math.sqrt(max(s2 - sigma**2, 0.0))
    return out


def plane_cores(F, x1, x2, labels, *, sigma: float, level: float = 0.99, confidence: float = 0.999,
                options=None, rng=None) -> np.ndarray:
    """Labels with every plane reduced to its flat core at the noise level ``sigma``.

    A plane found at a tolerance above the noise (``fhgraph.estimate`` seeks planes at 1 px or
    more) also holds matches whose parallax off it is measurable at the noise: its relief, and
    points off the plane near it. Their homography terms pull F and H_k by that parallax (on the
    Corridor frames' SIFT matches they made the F of such planes 1.6x MAGSAC's Zhang distance). The
    core of plane k is the largest set of its matches that one homography compatible with F
    explains within t_H = sigma^2 chi2_2(level): the RANSAC of the sequential search
    (:class:`fhgraph.detection.ransac.PlaneSearch`: 3-point compatible samples, MSAC, local
    optimization, adaptive stopping at ``confidence``) run on the plane's own matches. Its other
    matches get :data:`NO_PLANE` (their epipolar term). A plane whose core has fewer than 4 matches
    keeps all of its matches.

    Args:
        F: (3, 3) fundamental matrix in pixels.
        x1, x2: (N, 2) pixel coordinates; labels: (N,) ints (plane ids, -1, -2).
        sigma: the matches' noise, pixels per coordinate.
        level, confidence: probabilities in (0, 1), of the inlier test and of the RANSAC stop.
        options: :class:`PlaneDetectionOptions` (or a dict): the RANSAC's batch size, iterations, refits.
        rng: numpy.random.Generator, int seed or None.

    Returns:
        (N,) int64 labels: those of ``labels`` with each plane's matches off its core set to -1.
    """
    F = chk.check_matrix3(F, "F")
    x1, x2 = chk.check_pair(x1, x2)
    labels = chk.check_labels(labels, len(x1))
    sigma = chk.check_sigma(sigma)
    level = chk.check_probability(level, "level")
    confidence = chk.check_probability(confidence, "confidence")
    opts = as_options(options, PlaneDetectionOptions)
    gen = chk.as_rng(rng)
    out = labels.astype(np.int64, copy=True)
    ids = np.unique(labels[labels >= 0])
    if not len(ids):
        return out
    t_H = inlier_thresholds(sigma, level)[1]
    X1, x2n, Fn, _, _, s = common_frame(x1, x2, F)
    for k in ids:
        idx = np.flatnonzero(labels == k)
        if len(idx) < 4:
            continue
        H, inl = PlaneSearch(X1[idx], x2n[idx], t_H * s * s, Fn, opts, confidence, gen).run()
        if H is not None and inl.sum() >= 4:
            out[idx[~inl]] = NO_PLANE
    return out
