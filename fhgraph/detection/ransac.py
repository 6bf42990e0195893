"""Sequential RANSAC for planes compatible with F, with the a-contrario test: :func:`detect_planes`.

:func:`detect_planes` gives labels (N,) from point matches alone: a robust F, then sequential RANSAC
for homographies *compatible with F* (3-point minimal samples, H&Z Result 13.6), locally optimized
(LO-RANSAC), accepted only when significant (a-contrario test), and a final assignment of every point
to the plane that explains it best (nearest plane here, then the energy labelling of
:mod:`fhgraph.detection.labelling`). Thresholds: :mod:`fhgraph.detection.thresholds`.
"""

from __future__ import annotations

import math

import numpy as np

from .. import _checks as chk
from ..geometry import (
    left_null_vector,
    normalize_matrix,
    sampson_F,
    skew,
)
from ..options import as_options
from .compatible import common_frame, compatible_batch, dlt4_batch, fit_plane
from .labelling import energy_labels
from .options import PlaneDetectionOptions
from .robust_f import robust_F
from .support import hypothesis_errors, spread
from .thresholds import inlier_thresholds

__all__ = ["PlaneSearch", "detect_planes"]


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


def log10_binomial_tail(n: int, k: int, p: float) -> float:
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


#: the chance density is measured in the band of Sampson distances [sqrt(t), CHANCE_BAND sqrt(t))
CHANCE_BAND = 5.0


class PlaneSearch:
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
            return compatible_batch(self.A, self.e2, self.X1[idx], self.X2[idx])
        return dlt4_batch(self.X1[idx], self.X2[idx])

    def fit(self, inl: np.ndarray):
        """Homography refitted to the matches ``inl`` (compatible with F or free), or None."""
        return fit_plane(self.X1[inl], self.x2[inl], self.A, self.e2, self.opts.refit)

    def refine(self, H: np.ndarray):
        """Refit on the inliers to a fixed point: (H, inlier mask, MSAC cost)."""
        err = hypothesis_errors(H[None], self.X1, self.x2)[0]
        inl = err < self.t
        for _ in range(self.opts.refinement_rounds):
            if inl.sum() < 4:
                break
            H_new = self.fit(inl)
            if H_new is None:
                break
            err_new = hypothesis_errors(H_new[None], self.X1, self.x2)[0]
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
            err = hypothesis_errors(H[ok], self.X1, self.x2)
            err = np.minimum(err, self.t, out=err)  # in place; min(e, t) < t exactly where e < t
            cost = err.sum(axis=1)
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

    def log10_nfa(self, H: np.ndarray, inl: np.ndarray) -> float:
        """log10 of the number of false alarms of a plane H with the inliers ``inl`` among the pool.

        A-contrario test (Moisan and Stival, IJCV 2004, "ORSA"): under the chance model the pool's
        points fall at Sampson distances from H with a smooth density, so the probability p of falling
        within sqrt(t) is estimated from the points at distances in [sqrt(t), B sqrt(t)), B = 5: p = (their
        number + 1) / ((B - 1) (n - k)) when the errors are one-dimensional (points on their epipolar
        lines, a compatible H: distance along the line), (B^2 - 1) instead of B - 1 when two-dimensional
        (no F). NFA = C(n, s) P[Binomial(n - s, p) >= k - s], s the sample size: the expected number of
        minimal samples among the n points that would get at least as much support by chance.
        """
        n, k = len(inl), int(inl.sum())
        s = 3 if self.compatible else 4
        err = hypothesis_errors(H[None], self.X1, self.x2)[0]
        band = int(((err >= self.t) & (err < CHANCE_BAND**2 * self.t)).sum())
        area = (CHANCE_BAND - 1.0) if self.one_dimensional else (CHANCE_BAND**2 - 1.0)
        p = min((band + 1.0) / (area * max(n - k, 1)), 0.5)
        log_tests = (math.lgamma(n + 1) - math.lgamma(s + 1) - math.lgamma(n - s + 1)) / math.log(10.0)
        return log_tests + log10_binomial_tail(n - s, k - s, p)


def _renumber(found: np.ndarray, sizes: list[int]) -> np.ndarray:
    """Labels 0, 1, ... by decreasing plane size (ties in the order found); -1 stays."""
    order = np.argsort(-np.asarray(sizes, dtype=np.int64), kind="stable")
    rank = np.empty(len(sizes), dtype=np.int64)
    rank[order] = np.arange(len(sizes))
    labels = np.full(len(found), -1, dtype=np.int64)
    on = found >= 0
    labels[on] = rank[found[on]]
    return labels


def _reassign(planes, X1, x2n, F_ok, t, min_points, width, rounds, fit):
    """Each epipolar inlier to the plane of least Sampson error (15) if below t; refit; repeat.

    All in the normalized frame. Planes left with fewer than min_points points, or with collinear
    ones, are dropped (their points go to the other planes or to no plane). Returns labels 0, 1, ...
    in the order of ``planes`` (minus the dropped ones).
    """

    def assign(Hs):
        while Hs:
            E = hypothesis_errors(np.stack(Hs), X1, x2n)
            E[:, ~F_ok] = np.inf
            lab = np.argmin(E, axis=0)
            lab[E.min(axis=0) >= t] = -1
            keep = [k for k in range(len(Hs)) if (lab == k).sum() >= min_points
                    and min(spread(X1[lab == k, :2]), spread(x2n[lab == k])) > width]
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


def detect_planes(x1, x2, *, sigma=1.0, F=None, min_points: int = 8, max_planes: int | None = None,
                  confidence: float = 0.999, level: float = 0.99, rng=None, options=None,
                  refine_F=None, noise=None) -> np.ndarray:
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
       default), the labels are refined by minimizing an energy (PEARL, :mod:`fhgraph.detection.labelling`):
       the Sampson errors S_H / sigma^2 of the matches where below chi2_2(level), else 5 chi2_2(level)
       (a plane only takes matches that pass its inlier test; chi2_2(level) for "no plane"), a Potts
       term between neighbouring matches in (x1, x2) (``options.smoothness``, ``options.neighbours``)
       and a cost per plane (``options.label_cost``), by alpha-expansion over the planes found and up
       to 30 more candidates from local samples (``options.local_samples``), refitting the planes
       until the energy stops decreasing. Planes left with fewer than ``min_points`` points, whose
       points are collinear, or that fail the a-contrario test (``options.max_nfa``, a hundred times
       stricter here, as their homographies were fitted to the matches tested), are dropped. The
       planes are tested largest first; a plane must also pass the sequential search's bound on the
       matches that no larger plane kept explains (Sampson error (15) under it below noise^2
       chi2_2(level)): matches that a larger plane explains as well are no evidence of another
       plane. (On all its matches alone, chance planes passed: matches off the planes plus the part
       of a real plane where the two homographies cross. ``benchmarks/results/planes.md``, three
       planes and as many matches off them, 20 scenes per size: exactly 3 planes found in 16, 7 and 7
       of 20 scenes at N = 500, 2000 and 10^4 before, 16, 13 and 17 with this test; misclassified
       16.4, 22.0, 29.3% before, 13.4, 16.4, 16.0% with it. AdelaideRMF-H 5.42 -> 5.41%, the Corridor
       photo pairs' planes unchanged. At the strict bound this second test lost a distinct 25-match
       plane: 9 of its matches are within a larger plane's tolerance, and on the rest its log10 NFA is
       -1.58.)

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
        refine_F: callable (x1, x2, F0) -> F (3, 3), the Sampson refinement of step 1 (see
            :func:`fhgraph.detection.robust_F`); None: OpenCV's F is kept. :func:`fhgraph.detect_planes`
            passes :func:`fhgraph.front_end.refine_F` (Sampson LM by ``fhgraph.estimate``).
        noise: the matches' noise level in pixels, > 0, where the planes are sought at a larger
            ``sigma`` (``fhgraph.estimate(labels=None)`` with sigma="auto" seeks them at 1 px or more):
            the tolerance at which a larger plane explains a match in step 4's a-contrario test.
            None: ``sigma``. (At the search's 1 px, the small real walls of the Corridor's photos near
            the epipole are within the tolerance of bigger ones; at their measured noise, 0.1-0.4 px,
            they are not.)

    Returns:
        labels: (N,) int64, -1 = on no plane (outlier of F, off every plane found, or on a plane with
        fewer than ``min_points`` points), else 0, 1, ... with plane 0 the largest.
    """
    x1, x2 = chk.check_pair(x1, x2)
    sigma = chk.check_sigma(sigma)
    if noise is not None:
        noise = chk.check_sigma(noise, "noise")
    min_points = chk.check_int(min_points, "min_points", 4)
    if max_planes is not None:
        max_planes = chk.check_int(max_planes, "max_planes", 1)
    confidence = chk.check_probability(confidence, "confidence")
    t_F, t_H = inlier_thresholds(sigma, level)
    gen = chk.as_rng(rng)
    opts: PlaneDetectionOptions = as_options(options, PlaneDetectionOptions)
    if F is not None:
        F = normalize_matrix(chk.check_matrix3(F, "F"))
    elif opts.estimate_F and len(x1) >= 8:
        F = robust_F(x1, x2, t_F, confidence, opts, refine_F)

    n = len(x1)
    pool = np.ones(n, bool) if F is None else sampson_F(F, x1, x2) < t_F
    X1, x2n, Fn, _, _, s = common_frame(x1, x2, F)
    width = opts.min_width * sigma
    planes: list[np.ndarray] = []
    F_ok = pool.copy()
    while pool.sum() >= min_points and (max_planes is None or len(planes) < max_planes):
        idx = np.flatnonzero(pool)
        search = PlaneSearch(X1[idx], x2n[idx], t_H * s * s, Fn, opts, confidence, gen)
        H, inl = search.run()
        if H is None or inl.sum() < min_points:
            break
        if opts.max_nfa is not None and search.log10_nfa(H, inl) > math.log10(opts.max_nfa):
            break  # the best plane could be a chance alignment: so could every later one
        members = idx[inl]
        pool[members] = False
        if min(spread(x1[members]), spread(x2[members])) <= width:
            continue  # a line of points, not a plane: they join no plane
        planes.append(H)
    A = e2 = None
    if Fn is not None and opts.compatible:
        e2 = left_null_vector(Fn)
        A = skew(e2) @ Fn
    fits: dict = {}

    def fit(m):
        # the reassignment and the energy labelling refit planes whose matches did not change (a
        # fifth of the fits): the same matches give the same H, so each set of matches is fitted once
        key = m.tobytes()
        if key not in fits:
            fits[key] = fit_plane(X1[m], x2n[m], A, e2, opts.refit) if m.sum() >= 4 else None
        return fits[key]

    found = _reassign(planes, X1, x2n, F_ok, t_H * s * s, min_points, width * s, opts.refinement_rounds, fit)
    if opts.labelling == "energy" and F_ok.sum() >= 3:
        found = energy_labels(found, X1, x2n, np.column_stack([x1, x2]), F_ok, sigma * s, t_H / sigma**2,
                               A, e2, fit, min_points, width * s, max_planes, opts, gen,
                               lambda idx: PlaneSearch(X1[idx], x2n[idx], t_H * s * s, Fn, opts, confidence, gen),
                               t_taken=None if noise is None else t_H * (noise / sigma) ** 2 * s * s)
    return _renumber(found, [int((found == k).sum()) for k in range(int(found.max()) + 1)])
