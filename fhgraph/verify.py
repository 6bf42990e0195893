"""Verification of plane labels: :func:`verify_labels` keeps on each plane the points its homography
explains.

Given labels, it keeps on each plane only the points that its homography explains (Sampson error (15)
below the chi-square bound t_H of :func:`fhgraph.detection.inlier_thresholds`), refitting until
nothing changes. It sits on the refinement layer: homographies are fitted by
``fhgraph.estimate_homography`` (DLT, then Sampson LM in GTSAM).
"""

from __future__ import annotations

import numbers

import numpy as np

from . import _checks as chk
from .errors import DegenerateError
from .refine import estimate_homography
from .detection.thresholds import inlier_thresholds
from .geometry import sampson_H

__all__ = ["verify_labels"]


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
    is dropped: all its points get -1. Plane ids are kept (not renumbered); points labelled -1 or -2 keep
    their label.

    Args:
        x1, x2: (N, 2) pixel coordinates in views 1 and 2.
        labels: (N,) ints, -1 = on no plane, -2 = outlier (kept as is), k >= 0 = on plane k.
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
