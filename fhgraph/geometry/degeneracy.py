"""Degeneracy tests of point sets: collinearity, the rank of the linear F and H systems, and model
selection (GRIC) of one homography against F."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .linear import dlt_homography, eight_point
from .normalization import hartley_transform, to_homogeneous
from .sampson import sampson_F, sampson_H

__all__ = ["HomographySelection", "design_rank", "gric", "group_line_distances", "homography_selection",
           "is_collinear"]


def group_line_distances(x: np.ndarray, pos: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per group g of (N, 2) points x (the points with pos == g, n[g] of them): the RMS distance of
    its points to their centroid along the group's principal direction and across it (to its best
    line), pixels. Returns (along (G,), across (G,))."""
    G = len(n)
    c = np.stack([np.bincount(pos, x[:, 0], G), np.bincount(pos, x[:, 1], G)], axis=1) / n[:, None]
    p = x - c[pos]
    a = np.bincount(pos, p[:, 0] * p[:, 0], G)
    b = np.bincount(pos, p[:, 0] * p[:, 1], G)
    cc = np.bincount(pos, p[:, 1] * p[:, 1], G)
    t = 0.5 * np.arctan2(2.0 * b, a - cc)  # principal direction of the 2x2 scatter matrix
    across = np.bincount(pos, (p[:, 1] * np.cos(t)[pos] - p[:, 0] * np.sin(t)[pos]) ** 2, G)
    along = np.maximum(a + cc - across, 0.0)
    return np.sqrt(along / n), np.sqrt(across / n)


def is_collinear(x: np.ndarray, rtol: float = 1e-9) -> bool:
    """True when (N, 2) points lie on one line to relative precision ``rtol``: the RMS distance to
    their best line is at most rtol times their spread along it."""
    sv = np.linalg.svd(x - x.mean(axis=0), compute_uv=False)
    return bool(sv[1] / np.sqrt(len(x)) <= rtol * max(sv[0], 1e-300))


def design_rank(x1: np.ndarray, x2: np.ndarray, rows: int) -> int:
    """Numerical rank (relative 1e-9) of the Hartley-normalized linear system of x2^T F x1 = 0
    (rows == 1, N x 9) or of x2 ~ H x1 (rows == 2, 2N x 9), for (N, 2) matches x1, x2.

    F is determined (up to the rank-2 constraint) when the rank is 8, H when it is 8."""
    p1 = to_homogeneous(x1) @ hartley_transform(x1).T
    p2 = to_homogeneous(x2) @ hartley_transform(x2).T
    if rows == 1:
        M = (p2[:, :, None] * p1[:, None, :]).reshape(len(p1), 9)
    else:
        z = np.zeros_like(p1)
        M = np.vstack([np.hstack([z, -p2[:, 2:3] * p1, p2[:, 1:2] * p1]),
                       np.hstack([p2[:, 2:3] * p1, z, -p2[:, 0:1] * p1])])
    sv = np.linalg.svd(M, compute_uv=False)
    return int(np.sum(sv > 1e-9 * sv[0])) if sv[0] > 0 else 0


#: a given sigma is used up to this multiple of the noise estimated from the F fit (see homography_selection)
SIGMA_CAP = 1.5


def gric(e2: np.ndarray, sigma: float, d: int, k: int, r: int = 4, cap: bool = False) -> float:
    """Torr's Geometric Robust Information Criterion (Torr 1998, "Geometric motion segmentation and
    model selection", eq. 17) of a model of dimension d with k parameters fitted to n matches (points
    of an r-dimensional space: r = 4 for two views):

        GRIC = sum_i rho(e_i^2 / sigma^2) + lambda1 d n + lambda2 k,
        lambda1 = log r, lambda2 = log(r n), rho(t) = t, or min(t, 2 (r - d)) with ``cap=True``.

    e2: (n,) squared residuals (pixels^2: the Sampson errors (14) or (15)); sigma: noise, pixels.
    The cap is Torr's robust version (a point costs at most as much as an outlier); without it every
    point counts fully, as when the matches are known to be inliers. Lower is better.
    """
    e2 = np.asarray(e2, dtype=float)
    n = len(e2)
    with np.errstate(over="ignore", divide="ignore"):  # a tiny sigma: e2 / sigma^2 is inf (then capped)
        t = e2 / sigma / sigma
    if cap:
        t = np.minimum(t, 2.0 * (r - d))
    return float(np.sum(t) + np.log(r) * d * n + np.log(r * n) * k)


@dataclass(frozen=True)
class HomographySelection:
    """GRIC of one homography (d = 2, k = 8) and of F (d = 3, k = 7) fitted to all matches.

    gric_H, gric_F: the criteria (:func:`gric`); sigma: the noise used, pixels; homography: True when
    one homography explains the matches as well as F (gric_H <= gric_F): all points on one plane, or
    a pure rotation (equal camera centres), where F is not determined by the matches.
    """

    gric_H: float
    gric_F: float
    sigma: float

    @property
    def homography(self) -> bool:
        return self.gric_H <= self.gric_F


def homography_selection(x1: np.ndarray, x2: np.ndarray, sigma: float | None = None, *,
                         cap: bool = False, max_points: int = 2000, F: np.ndarray | None = None) -> HomographySelection:
    """Model selection (GRIC, Torr 1998) between one homography for all (N, 2) pixel matches x1, x2
    (N >= 8) and a fundamental matrix.

    The fits are the normalized DLT H (its null vector from the normal equations: the test needs
    the fit's Sampson errors, not a precise H) and 8-point F on all matches; their Sampson errors (15) and (14)
    enter :func:`gric`. sigma: the noise of the points, pixels; None estimates it from the F fit
    (F explains the matches whether or not they are planar): sigma_F^2 = sum (14) / (N - 7). A given
    sigma is used up to SIGMA_CAP * sigma_F: an overstated sigma makes real parallax look like noise
    (measured: forward motion of 1.5 units at depth 12, 0.3 px noise, fits one homography at sigma
    1 px; the Corridor's adjacent pairs at sigma 2 px), while on planar data sigma_F is close to the
    true noise (0.93 of it at N = 60, the F fit absorbing some), so a right sigma is used as given.
    cap: Torr's robust rho (for matches that may contain outliers). F: the 8-point F of all the
    matches when the caller has it already (it is not recomputed). max_points: above this many
    matches, a fixed random subset of max_points is used (the criteria's difference grows with N, so
    2000 decide as clearly as more; measured at 100,000 matches on a loaded machine: 0.08 s against
    0.44 s for all of them, the whole estimate taking 1.0 s in the same run).

    On noisy planar matches the homography wins because it explains each match with one dimension
    less (2 instead of 3 of the 4 coordinates): its criterion is lower by about N (log 4 - 1) - log(4N)
    in expectation; F wins as soon as the points off one plane show parallax of a few sigma.
    """
    n = len(x1)
    if n < 8:
        raise ValueError(f"x1, x2: model selection between H and F needs at least 8 matches, got {n}")
    if n > max_points:  # a fixed random subset (seed 0): the decision is as clear, at a fraction of the cost
        keep = np.sort(np.random.default_rng(0).choice(n, max_points, replace=False))
        x1, x2, n = x1[keep], x2[keep], max_points
    eF = sampson_F(eight_point(x1, x2) if F is None else F, x1, x2)
    eH = sampson_H(dlt_homography(x1, x2, gram=True), x1, x2)
    sigma_F = float(np.sqrt(np.sum(eF) / (n - 7))) if n > 7 else np.inf
    sigma = sigma_F if sigma is None else min(float(sigma), SIGMA_CAP * sigma_F)
    sigma = max(float(sigma), 1e-12 * max(float(np.ptp(x1)), float(np.ptp(x2)), 1.0))
    return HomographySelection(gric_H=gric(eH, sigma, 2, 8, cap=cap), gric_F=gric(eF, sigma, 3, 7, cap=cap),
                               sigma=sigma)
