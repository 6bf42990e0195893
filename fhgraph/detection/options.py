"""The settings of plane detection: :class:`PlaneDetectionOptions`."""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from .. import _checks as chk

__all__ = ["F_METHODS", "REFITS", "PlaneDetectionOptions"]


F_METHODS = ("magsac", "accurate", "both", "adaptive")

REFITS = ("compatible", "dlt")


@dataclass(frozen=True)
class PlaneDetectionOptions:
    """Settings of :func:`fhgraph.detection.detect_planes`.

    Attributes:
        max_iterations: most minimal samples drawn for one plane (the adaptive bound
            log(1 - confidence) / log(1 - w^s), w the inlier ratio of the best plane so far and s the
            sample size, usually stops much earlier).
        batch_size: minimal samples scored together (one vectorized block).
        refinement_rounds: most refit-and-recount rounds of the local optimization of a plane (refit
            on the inliers, inliers recounted, until the inlier set is a fixed point), and most
            assign-and-refit rounds of the final assignment.
        compatible: draw 3-point homographies compatible with F (H&Z Result 13.6) when an F is given
            or estimated; False: plain 4-point DLT samples (the epipolar outlier test still applies).
        refit: how a plane is refitted to its inliers: "dlt" (the normalized DLT, 8 parameters) or
            "compatible" (H = A - e2 v^T, the 3 parameters v fitted by Gauss-Newton on the Sampson
            errors (15) with F held fixed; only with an F and ``compatible``). Compatible refits
            inherit the errors of the robust F; on AdelaideRMF-H (19 scenes, sigma 1 px, 5 runs) DLT
            refits gave a mean misclassification of 5.3% against 6.8% (energy labelling) and 6.9%
            against 8.0% (nearest-plane labelling). Samples are compatible either way.
        estimate_F: when ``F`` is not given, estimate it robustly (OpenCV USAC, then Sampson
            refinement, see ``F_refinement_rounds``) to reject points that are outliers of the
            epipolar geometry and to draw compatible samples. False: no F at all (4-point samples,
            no epipolar outlier test).
        F_method: "adaptive" (the default, see below), "accurate" (``cv2.USAC_ACCURATE``: GC-RANSAC local optimization, SPRT; its
            threshold is the bound on the Sampson distance, as here) or "magsac"
            (``cv2.USAC_MAGSAC``, MAGSAC++, which reads the threshold as an upper bound of the noise),
            or "both": each, refined, and the one of least MSAC score sum_i min(S_F,i, t_F) over all
            matches is kept (more robust at high outlier ratios, twice OpenCV's time); or "adaptive":
            "both" only when fewer than ``robust_f.ADAPTIVE_INLIER_RATIO`` (35%) of the matches are
            inliers of the first F.
        F_max_iterations: iteration limit passed to OpenCV.
        F_max_matches: most matches given to OpenCV's robust F (a spatially stratified subsample,
            :func:`fhgraph.detection.subsample.stratified_subsample`; the F found is scored and refined
            on all matches). OpenCV's USAC throws ``bad_alloc`` at about 50,000 matches and crashes the
            process at about 70,000 (issue 14).
        max_matches: most matches the plane search works on (``fhgraph.estimate(labels=None)``): above
            it, planes are found in a stratified subsample of this size and every match is then
            assigned to them by the re-assignment (the search costs grow faster than N; the
            assignment is linear; with more matches than this the "energy" re-assignment becomes
            "chi2", as alpha-expansion over 10^5 matches takes about 20 s). Above the 2084 matches
            of the largest AdelaideRMF-H scene.
        F_refinement_rounds: rounds of Sampson LM refinement of F (``fhgraph.estimate`` with
            ``method="separate"`` and no planes) on its current inliers, each followed by a recount of
            the inliers; 0 keeps OpenCV's F. The refinement belongs to the refinement layer, which the
            detection package does not import: it runs when a ``refine_F`` callable is passed
            (``fhgraph.detect_planes`` passes :func:`fhgraph.front_end.refine_F`).
        min_width: a plane's points must span an area: in both views their RMS distance to their
            best-fitting line must exceed ``min_width * sigma`` pixels. A best support that does not is
            a line of points (any plane through it fits); those points are put on no plane.
        max_nfa: significance bound of the a-contrario test (Moisan and Stival 2004): a plane is
            accepted only when its number of false alarms, the expected number of minimal samples
            that would gather as much support by chance, is below this; None: no test (every plane
            with ``min_points`` inliers is accepted).
        assignment: only for ``fhgraph.estimate(labels=None)``: how matches are re-assigned after the
            joint refinement: "energy" (:func:`fhgraph.detection.energy_assignment`: the energy of the
            labelling step with the jointly refined homographies held fixed), "chi2" (a match goes to the best plane
            whose chi-square test S_H <= sigma^2 chi2_2(level) passes, else to no plane if its epipolar
            test passes, else it is an outlier) or "gric" (Torr's GRIC per match: plane or no plane by
            the smaller of S_H / sigma^2 + 2 ln 4 and S_F / sigma^2 + 3 ln 4; it leaves more
            low-parallax points off the planes). Measured on 4 synthetic scenes (3 planes of 60, 60
            off, 30% outliers, sigma 1): misclassification 11.4% (energy), 12.5% (chi2), 22.7% (gric);
            F error (18) over that of the estimate from the true labels 1.05, 1.07, 1.09. On
            AdelaideRMF-H (sigma 1 px): 5.3% (energy) against 5.8% (chi2).
        reassignment_rounds: most refine-and-reassign rounds of ``estimate(labels=None)``.
        labelling: the final assignment of matches to the planes found (step 4 of
            :func:`fhgraph.detection.detect_planes`): "energy" (PEARL, see
            :mod:`fhgraph.detection.labelling`: the Sampson errors, a smoothness term between
            neighbouring matches and a cost per plane, minimized by alpha-expansion over the planes
            found and more candidates from local samples) or
            "nearest" (each match to the plane of least Sampson error below t_H, planes refitted,
            repeated; no spatial term). Measured on AdelaideRMF-H (sigma 1 px, 5 runs): mean
            misclassification 5.3% (energy) against 6.9% (nearest), at about 0.45 s against 0.05 s per
            scene (100-2000 matches). On the Corridor (55 pairs, per-pair detection, sigma 0.5) the
            joint F's mean distance to the calibrated F is 5.79 px against 6.07 px.
        smoothness: lambda of the energy, the cost (in units of S_H / sigma^2) of two matches that
            are close in (x1, x2) taking different labels.
        neighbours: k of the k-nearest-neighbour graph of the smoothness term.
        label_cost: beta of the energy, the cost of one plane (in units of S_H / sigma^2).
        local_samples: candidate homographies drawn from neighbourhoods (3 matches among the
            ``neighbours`` nearest of a random match, compatible with F) for the energy labelling; at
            most 30 of them (the best by inlier count, distinct inlier sets) become labels. 150 and 30
            (from 300 and 60): AdelaideRMF-H ``estimate(None)``, 2 runs, 5.48% against 5.15%
            misclassification at 104 against 116 ms per scene (issue 15's 100 ms budget).
    """

    max_iterations: int = 2000
    batch_size: int = 100
    refinement_rounds: int = 10
    compatible: bool = True
    estimate_F: bool = True
    F_method: str = "adaptive"
    F_max_iterations: int = 10_000
    F_max_matches: int = 5000
    max_matches: int = 2500
    F_refinement_rounds: int = 2
    min_width: float = 3.0
    refit: str = "dlt"
    max_nfa: float | None = 1.0
    assignment: str = "energy"
    reassignment_rounds: int = 5
    labelling: str = "energy"
    smoothness: float = 1.0
    neighbours: int = 10
    label_cost: float = 40.0
    local_samples: int = 150

    def __post_init__(self):
        for name, low in (("max_iterations", 1), ("batch_size", 1), ("refinement_rounds", 0),
                          ("F_max_iterations", 1), ("F_refinement_rounds", 0), ("reassignment_rounds", 1),
                          ("F_max_matches", 8), ("max_matches", 8)):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, numbers.Integral) or val < low:
                raise ValueError(f"{name}: expected an integer >= {low}, got {val!r}")
        for name in ("compatible", "estimate_F"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"{name}: expected True or False, got {getattr(self, name)!r}")
        chk.check_choice(self.F_method, "F_method", F_METHODS)
        chk.check_choice(self.refit, "refit", REFITS)
        chk.check_choice(self.assignment, "assignment", ("energy", "chi2", "gric"))
        chk.check_choice(self.labelling, "labelling", ("energy", "nearest"))
        for name in ("smoothness", "label_cost"):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, numbers.Real) or not (np.isfinite(val) and val >= 0):
                raise ValueError(f"{name}: expected a finite number >= 0, got {val!r}")
        for name, low in (("neighbours", 1), ("local_samples", 0)):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, numbers.Integral) or val < low:
                raise ValueError(f"{name}: expected an integer >= {low}, got {val!r}")
        w = self.min_width
        if isinstance(w, bool) or not isinstance(w, numbers.Real) or not (np.isfinite(w) and w >= 0):
            raise ValueError(f"min_width: expected a finite number >= 0 (units of sigma), got {w!r}")
        a = self.max_nfa
        if a is not None and (isinstance(a, bool) or not isinstance(a, numbers.Real) or not a > 0):
            raise ValueError(f"max_nfa: expected a number > 0 or None, got {a!r}")
