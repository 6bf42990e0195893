"""Refinement of labelled matches: check -> initialize -> refine -> result, for every model and for one H alone.

:func:`estimate_labelled` is ``fhgraph.estimate`` with labels given (the API layer, :mod:`fhgraph.api`,
checks the common arguments and composes detection and refinement for ``labels=None``);
:func:`estimate_homography` estimates one homography alone. Both are pipelines of named steps over
immutable problems (:class:`fhgraph.graph.problem.PairProblem`):

1. check: labels, planes (collinearity), whether the model is determined, priors, robust loss;
2. initialize: the linear estimates (normalized 8-point F, DLT H_k, or a warm start), the model's
   parameters from them (Algorithm 1) in the common-scale normalized frame;
3. refine: Levenberg-Marquardt, restarted from where a slow run ended, IRLS for a robust loss, the
   a posteriori sigma;
4. result: F, H_k, e2, costs and residuals in pixels, and the :class:`fhgraph.uncertainty.Solution`
   that answers covariance queries.

The model of an uncalibrated estimate is a class of :mod:`fhgraph.graph.models` (``model_class``),
and the pipeline uses only the attributes and methods the class declares; the calibrated estimate
(:func:`estimate_calibrated`) has its own orchestration (candidate poses, the rotation-only test,
the planar ambiguity) around the same steps.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import _checks as chk
from .detection.thresholds import chi2_quantile
from .errors import DegenerateError
from .geometry import dlt_homography, eight_point, left_null_vector, normalize_matrix, normalize_vector, sampson_F, \
    sampson_H
from .geometry import essential as ess
from .geometry.degeneracy import design_rank, group_line_distances, homography_selection, is_collinear
from .geometry.frames import Frame
from .geometry.linear import plane_parallax_F
from .geometry.relief import estimate_reliefs, plane_relief_parts, relief_whitening, whitening_strength
from .graph.keys import Keys
from .graph.models import Calibrated, PairModel, RotationOnly, SingleHomography, model_class
from .graph.noise import ResidualNoise
from .graph.problem import PairData, PairProblem
from .graph.solve import SolveOutput, solve
from .options import SolverOptions, as_options
from .priors import EpipolePrior
from .results import HomographyResult, Status, TwoViewResult
from .robust import RobustLoss
from .uncertainty import Solution

__all__ = ["METHODS", "PARAMETERIZATIONS", "estimate_labelled", "estimate_calibrated", "estimate_homography",
           "split_labels", "cost_terms"]

#: the estimation methods of :func:`fhgraph.estimate` (the paper's SIMU, LM and NORM)
METHODS = ("joint", "separate", "linear")
PARAMETERIZATIONS = ("reduced", "full")

#: relief="estimate": the F(n - 3, n) test level at which a plane is called not flat (a flat plane keeps
#: tau_k = 0 with this probability), and the most rounds of re-estimating tau_k and solving again
RELIEF_LEVEL = 0.99
_RELIEF_ROUNDS = 4
_RELIEF_SETTLED = 0.02
#: the iterations of the first (flat) solve, which only feeds the first relief estimate (from the
#: linear start, one LM step leaves the cost within about 1e-5 of its minimum on simulated scenes;
#: the relief is re-estimated at every converged solve until it settles)
_RELIEF_START_ITERATIONS = 1

#: a solve that takes more iterations than this is restarted from its end (see _refine), at most
#: _MAX_RESTARTS times; well-conditioned problems take 3-6 iterations
_RESTART_AFTER = 30
_MAX_RESTARTS = 10


def split_labels(labels: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """(mask of points on no plane, sorted plane ids)."""
    return labels < 0, sorted(int(k) for k in np.unique(labels[labels >= 0]))


def cost_terms(F, Hs, ids, x1, x2, labels):
    """Per-point residuals (pixels) and their cost (16), from pixel-frame F and H_k (plane ids ``ids``)."""
    res = np.zeros(len(x1))
    off = labels < 0
    if off.any():
        res[off] = np.sqrt(sampson_F(F, x1[off], x2[off]))
    for pid, H in zip(ids, Hs):
        m = labels == pid
        res[m] = np.sqrt(sampson_H(H, x1[m], x2[m]))
    return res, float(np.sum(res**2))


# -- 1. check --------------------------------------------------------------------------------------

def _check_planes(x1, x2, labels, sigma):
    off, ids = split_labels(labels)
    if not ids:
        return off, ids
    on = ~off
    pos = np.searchsorted(ids, labels[on])
    n = np.bincount(pos, minlength=len(ids))
    for pid, c in zip(ids, n):
        if c < 4:
            raise ValueError(f"labels: plane {pid} has {c} point(s); a plane needs at least 4 points")
    # both views in one pass: view 2's groups are numbered after view 1's
    G = len(ids)
    along, across = group_line_distances(np.concatenate([x1[on], x2[on]]), np.concatenate([pos, pos + G]),
                                         np.concatenate([n, n]))
    for k, pid in enumerate(ids):
        for name, g in (("view 1", k), ("view 2", G + k)):
            limit = sigma if sigma != "estimate" else 1e-6 * along[g]
            if across[g] <= limit:
                raise DegenerateError(
                    f"plane {pid}: its {n[k]} points are (nearly) collinear in {name} (RMS distance "
                    f"{across[g]:.3g} px to their best line, not more than {limit:.3g} px, the noise level), "
                    "so its homography is not determined; label them -1 or add points that span the plane")
    return off, ids


def _check_determined(x1, x2, labels, ids: list, model: type[PairModel]):
    off = labels < 0
    n_off, n = int(off.sum()), len(x1)
    if not ids and n < 8:
        raise ValueError(f"x1, x2: {n} point(s) on no plane; F needs at least 8 points when no plane is labelled")
    if len(ids) == 1 and n_off < 2:
        raise DegenerateError(
            f"all points but {n_off} lie on plane {ids[0]}: F is not determined (it needs at least 2 points "
            "off the plane, or a second plane); the homography still is: use "
            "fhgraph.estimate_homography(x1, x2) for it alone")
    if model.independent or not ids:
        # F from the epipolar constraints of all points: needs an 8-dimensional row space (a joint
        # model with a plane gets the rest from the plane)
        rank = design_rank(x1, x2, 1)
        if rank < 8 and not (not model.independent and len(ids) >= 1):
            raise DegenerateError(
                f"no epipole can be found: the {n} matches give only {rank} independent epipolar equations "
                "(F needs 8): too few distinct matches, repeated points, or all points on one plane (then "
                "label them as a plane and use fhgraph.estimate_homography)"
                + (f"; the points off plane {ids[0]} seem to lie on it" if len(ids) == 1 else ""))
    if model.independent:  # each H alone from its own points (the joint H also borrows from F)
        for pid in ids:
            m = labels == pid
            if design_rank(x1[m], x2[m], 2) < 8:
                raise DegenerateError(
                    f"plane {pid}: its {int(m.sum())} points do not determine a homography (fewer than 4 in "
                    "general position, e.g. all but one collinear); use method='joint' with points off the "
                    "plane, or add points that span the plane")


def _check_not_one_homography(x1, x2, ids, sigma, robust, F8=None):
    """DegenerateError when one homography explains all matches as well as F (GRIC, Torr 1998; see
    :func:`fhgraph.geometry.degeneracy.homography_selection`): noisy planar or pure-rotation data, where
    an estimated F would be arbitrary (noise-free data is caught by the rank tests before)."""
    if len(x1) < 8:
        return
    sel = homography_selection(x1, x2, None if sigma == "estimate" else sigma, cap=robust is not None, F=F8)
    if sel.homography:
        raise DegenerateError(
            f"the matches fit one homography as well as F: all points on one plane, or a pure rotation (GRIC "
            f"{sel.gric_H:.1f} for H against {sel.gric_F:.1f} for F at sigma {sel.sigma:.3g} px), so F is not "
            "determined; use fhgraph.estimate_homography(x1, x2) for the homography"
            + (f" (the points off plane {ids[0]} seem to lie on it)" if len(ids) == 1 else ""))


def _check_priors(priors, method: str) -> tuple:
    if priors is not None and not isinstance(priors, (list, tuple)):
        raise TypeError(f"priors: expected a list of fhgraph prior objects, got {type(priors).__name__}")
    priors = tuple(priors or ())
    for p in priors:
        if not hasattr(p, "factors"):
            raise TypeError(f"priors: expected fhgraph prior objects, got {type(p).__name__}")
    if priors and method == "linear":
        raise ValueError("priors: the linear method takes no priors; use method='joint' or 'separate'")
    return priors


def _check_robust(robust, method: str):
    if robust is not None and not isinstance(robust, RobustLoss):
        raise TypeError(f"robust: expected a fhgraph.RobustLoss or None, got {type(robust).__name__}")
    if robust is not None and method == "linear":
        raise ValueError("robust: the linear method takes no robust loss; use method='joint' or 'separate'")
    return robust


def _check_relief(relief, method: str, ids: list):
    """None (the paper's model: no relief anywhere), "estimate", or {plane id: tau_k px} (> 0 only)."""
    def number(v, name):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not np.isfinite(v) \
                or v < 0:
            raise ValueError(f"{name}: expected a finite number of pixels >= 0, 'estimate' or a dict plane id -> "
                             f"pixels, got {chk.plain(v)!r}")
        return float(v)

    if isinstance(relief, str):
        if relief != "estimate":
            raise ValueError(f"relief: expected a number of pixels >= 0, 'estimate' or a dict plane id -> pixels, "
                             f"got {relief!r}")
        out = "estimate"
    elif isinstance(relief, dict):
        unknown = sorted(set(relief) - set(ids), key=repr)
        if unknown:
            raise ValueError(f"relief: plane(s) {unknown} are not among the labelled planes {ids}")
        out = {int(k): number(v, f"relief[{k!r}]") for k, v in relief.items()}
        out = {k: v for k, v in out.items() if v > 0} or None
    else:
        tau = number(relief, "relief")
        out = {pid: tau for pid in ids} if tau > 0 else None
    if out is not None and method != "joint":
        raise ValueError(f"relief: only the joint model has plane relief (method={method!r}); use relief=0.0 "
                         "or method='joint'")
    return out if ids else None  # no plane: nothing has relief (F alone)


def _parse_initial(initial, ids):
    """(F or None, {plane id: H}) from a warm start dict or a previous result."""
    if initial is None:
        return None, {}
    if hasattr(initial, "F") and hasattr(initial, "H"):
        initial = {"F": initial.F, "H": initial.H}
    if not isinstance(initial, dict):
        raise TypeError(f"initial: expected a dict with 'F' and/or 'H', a result, or None, got {type(initial).__name__}")
    unknown = sorted(set(initial) - {"F", "H"})
    if unknown:
        raise ValueError(f"initial: unknown key(s) {unknown}; expected 'F' and/or 'H'")
    F = initial.get("F")
    if F is not None:
        F = chk.check_matrix3(F, "initial['F']")
        sv = np.linalg.svd(F, compute_uv=False)
        if not (sv[1] > 1e-12 * sv[0] and sv[2] <= 1e-6 * sv[0]):  # rank 2 (an epipole in each view)
            raise ValueError(f"initial['F']: expected a rank-2 fundamental matrix (smallest singular value at most "
                             f"1e-6 of the largest, the middle one not zero), got singular values "
                             f"{[float(f'{v:.3g}') for v in sv / sv[0]]} relative to the largest; "
                             "fhgraph.geometry.enforce_rank2 gives the nearest rank-2 matrix")
    Hd = initial.get("H") or {}
    if not isinstance(Hd, dict):
        raise TypeError("initial['H']: expected a dict plane id -> (3, 3) H")
    out = {}
    for k, H in Hd.items():
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
            raise TypeError(f"initial['H']: expected integer plane ids as keys, got {k!r}")
        if int(k) not in ids:
            raise ValueError(f"initial['H']: plane {k} is not among the labelled planes {ids}")
        out[int(k)] = chk.check_matrix3(H, f"initial['H'][{k}]")
    return F, out


@dataclass(frozen=True)
class _Inputs:
    """Checked inputs of a labelled estimate (pixels)."""

    x1: np.ndarray
    x2: np.ndarray
    labels: np.ndarray
    ids: list
    method: str
    model: type | None  # the model class (None for method="linear")
    sigma: object  # pixels, or "estimate"
    options: SolverOptions
    priors: tuple
    robust: RobustLoss | None
    relief: object  # None, "estimate" or {plane id: tau_k px}
    F0: np.ndarray | None  # warm start
    H0: dict
    F8: np.ndarray | None = None  # the normalized 8-point F of all matches (N >= 8)


def _check(x1, x2, labels, method, sigma, parameterization, initial, options, priors, robust, relief,
           degeneracy_test=True) -> _Inputs:
    labels = chk.check_labels(labels, len(x1))
    _, ids = _check_planes(x1, x2, labels, sigma)
    model = None if method == "linear" else model_class(method, parameterization)
    _check_determined(x1, x2, labels, ids, model or model_class("separate"))
    priors = _check_priors(priors, method)
    robust = _check_robust(robust, method)
    relief = _check_relief(relief, method, ids)
    # the normalized 8-point F of all matches: the degeneracy test and the initialization share it
    # (neither needs it for a warm-started F without the test: the refits of the robust front end)
    F8 = eight_point(x1, x2) if len(x1) >= 8 and degeneracy_test else None
    if degeneracy_test:
        _check_not_one_homography(x1, x2, ids, sigma, robust, F8)
    F0, H0 = _parse_initial(initial, ids)
    if F8 is None and F0 is None and len(x1) >= 8:
        F8 = eight_point(x1, x2)
    return _Inputs(x1, x2, labels, ids, method, model, sigma, options, priors, robust, relief, F0, H0, F8)


# -- 2. initialize -----------------------------------------------------------------------------------

def _initial_F(x1, x2, labels, ids, Hs, fallback_only=False, F8=None):
    """The 8-point F on all points when at least 8 lie on no plane; otherwise the best, by the Sampson
    cost (14) on all points, of the 8-point F and the plane-plus-parallax F of each plane."""
    cands = []
    if len(x1) >= 8 and not fallback_only:
        cands.append(eight_point(x1, x2) if F8 is None else F8)
        if np.sum(labels < 0) >= 8:
            return cands[0]
    for pid, H in zip(ids, Hs):
        other = labels != pid
        if other.sum() >= 2:
            F = plane_parallax_F(H, x1[other], x2[other])
            if F is not None:
                cands.append(F)
    if not cands:
        raise DegenerateError("no epipole can be found: fewer than 8 points and no plane with 2 points off it")
    costs = [float(np.sum(sampson_F(F, x1, x2))) for F in cands]
    return cands[int(np.argmin(costs))]


def _linear_estimates(c: _Inputs):
    """(F, [H_k]) in pixels: the warm start where given, else the normalized DLT per plane and the
    8-point F (independent models: on all points; joint: see :func:`_initial_F`)."""
    x1, x2, labels, ids = c.x1, c.x2, c.labels, c.ids
    Hs = [c.H0[pid] if pid in c.H0 else dlt_homography(x1[labels == pid], x2[labels == pid]) for pid in ids]
    if c.F0 is not None:
        return (normalize_matrix(c.F0) if c.model is None else c.F0), Hs
    if c.model is None:  # NORM: the 8-point F where it can be had
        return (c.F8 if len(x1) >= 8 else _initial_F(x1, x2, labels, ids, Hs, True)), Hs
    if c.model.independent and len(x1) >= 8:
        return c.F8, Hs
    return _initial_F(x1, x2, labels, ids, Hs, F8=c.F8), Hs


def _initialize(c: _Inputs, F0, Hs) -> tuple[PairProblem, dict]:
    """The problem in the common-scale normalized frame and the model's initial parameters."""
    frame = Frame.common_scale(c.x1, c.x2)
    x1n, x2n = frame.points(c.x1, c.x2)
    model, params = c.model.initialize(Keys(), frame.F_to_frame(F0), [frame.H_to_frame(H) for H in Hs])
    sigma_used = 1.0 if c.sigma == "estimate" else c.sigma
    data = PairData(x1=x1n, x2=x2n, labels=c.labels, plane_ids=c.ids, frame=frame)
    return PairProblem(data, model, ResidualNoise(sigma_used * frame.s), params, c.priors), params


# -- 3. refine ---------------------------------------------------------------------------------------

@dataclass
class _Refined:
    problem: PairProblem  # the last problem solved (its model, noise and weights)
    out: SolveOutput
    iterations: int
    history: list  # GTSAM errors of every run, initial first
    sigma: float  # pixels
    relief: dict  # plane id -> tau_k px (joint models), {} otherwise
    unmodelled: dict  # plane position -> along variance left out of the model (normalized frame; relief="estimate")


def _weights(problem: PairProblem, values, robust: RobustLoss) -> dict:
    """Per residual group, the square roots of the IRLS weights of its points at ``values``."""
    s = problem.frame.s
    return {key: np.sqrt(robust.weight(d / s)) for key, d in problem.distances(problem.read(values)).items()}


def _solve_with_restarts(problem: PairProblem, values0, options) -> tuple[PairProblem, SolveOutput, int, list]:
    out = solve(problem.graph(), values0, options)
    iterations, history = out.iterations, list(out.history)
    for _ in range(_MAX_RESTARTS):
        if out.iterations <= _RESTART_AFTER:
            break
        # A slow solve crawls along a curved valley (seen with the epipole near infinity, where LM's
        # damping stays high): the parameters are derived afresh from the current F and H (Algorithm 1:
        # the same F and H, a new zero row j, the gauge anchored here) and LM starts again; the restart
        # is kept when it lowers the cost.
        Fc, Hc = problem.FH(problem.read(out.values))
        restarted = problem.model.restart(Fc, Hc)
        if restarted is None:
            break
        model_c, params_c = restarted
        cand = problem.replace(model=model_c, gauge=params_c)  # the same data and residual terms
        out_c = solve(cand.graph(), cand.values(params_c), options)
        iterations += out_c.iterations
        better = out_c.history[-1] < out.history[-1] * (1.0 - 1e-12)
        if better or (out_c.status == Status.CONVERGED and out_c.history[-1] <= out.history[-1] * (1.0 + 1e-12)):
            problem, out = cand, out_c  # lower, or as low and converged (the earlier run hit the limit)
            history += out_c.history[1:]
        if not better:
            break
    return problem, out, iterations, history


def _irls(problem: PairProblem, out: SolveOutput, robust: RobustLoss, options) -> tuple[PairProblem, SolveOutput, int]:
    """Iteratively reweighted solves until the per-point weights settle."""
    its = 0
    for _ in range(robust.max_rounds):
        w = _weights(problem, out.values, robust)
        old = problem.noise.weights
        change = max((np.abs(w[k] - old[k]).max() if k in old else np.inf) for k in w)
        problem = problem.replace(noise=problem.noise.reweighted(w))
        if change < robust.tolerance:
            break
        out = solve(problem.graph(), out.values, options)
        its += out.iterations
    return problem, out, its


def _relief(problem: PairProblem, out: SolveOutput, c: _Inputs,
            finish: bool = False) -> tuple[PairProblem, SolveOutput, int, dict, dict]:
    """Plane relief (:mod:`fhgraph.geometry.relief`): each plane's residual rows whitened by
    I - c_k u u^T along its relief directions u, re-estimated at each solution ("estimate": tau_k by
    variance components at RELIEF_LEVEL against the pair's pooled noise, shrunk across its planes; a
    number: tau_k given, against the noise sigma or, with sigma="estimate", the pair's pooled across
    scale) and solved again, until every plane's whitening changes by less than _RELIEF_SETTLED
    (strength c_k and the turn of its directions; the along weights by less than 2%) or _RELIEF_ROUNDS
    solves. ``finish``: ``out`` stopped after _RELIEF_START_ITERATIONS; when no plane has relief it is
    solved on to the caller's tolerance (every other round already is). Also returns, for
    relief="estimate", each plane called flat's along variance beyond the noise
    (``ReliefEstimate.excess2``, 0 if below it; normalized frame): what the estimate's covariance adds
    (:class:`fhgraph.uncertainty.Solution`)."""
    data, s = problem.data, problem.frame.s
    masks = data.masks()[1]
    rows = [np.flatnonzero(m) for m in masks]  # the planes' points, in position order
    cut = np.cumsum([len(i) for i in rows])[:-1]
    at, pos = np.concatenate(rows), np.repeat(np.arange(len(rows)), [len(i) for i in rows])
    x1, x2 = data.x1[at], data.x2[at]
    applied, strength, dirs = {pid: 0.0 for pid in c.ids}, {}, {}  # tau_k, c_k and u of the problem's whitening
    its = 0
    for round_ in range(_RELIEF_ROUNDS + 1):
        Fn, Hn = problem.FH(problem.read(out.values))
        r, u = plane_relief_parts(Fn, np.array([Hn[k] for k in range(len(rows))])[pos], x1, x2)
        R, us = np.split(r, cut, axis=1), np.split(u, cut)
        if c.relief == "estimate" or c.sigma == "estimate":  # the second: for the pair's pooled noise level
            ests = estimate_reliefs([R[k] for k in range(len(c.ids))], us, RELIEF_LEVEL)
        ratios, taus = {}, {}
        for k, pid in enumerate(c.ids):
            if c.relief == "estimate":
                ratios[k], taus[pid] = ests[k].ratio2, float(np.sqrt(ests[k].tau2)) / s
            else:
                tau = c.relief.get(pid, 0.0)
                noise2 = ests[k].s2 / s**2 if c.sigma == "estimate" else c.sigma**2
                ratios[k], taus[pid] = (tau * tau / noise2 if noise2 > 0 else 0.0), tau
        new = {k: whitening_strength(r2) for k, r2 in ratios.items() if r2 > 0}
        # the whitening I - c u u^T moves by |c - c_old| plus about c |sin| of the directions' turn
        if new.keys() == strength.keys() and all(
                abs(new[k] - strength[k]) + new[k] * np.abs(us[k][:, 0] * dirs[k][:, 1] - us[k][:, 1] * dirs[k][:, 0]).max()
                < _RELIEF_SETTLED for k in new):
            if finish and not strength:  # flat everywhere: the paper's model, finished from the loose solve
                problem, out, n, _ = _solve_with_restarts(problem, out.values, c.options)
                its += n
            break  # settled
        if round_ == _RELIEF_ROUNDS:
            break
        W = {k: relief_whitening(us[k], ratios[k]) for k in new}
        problem = problem.replace(noise=problem.noise.with_whitening(W))
        applied, strength, dirs = taus, new, {k: us[k] for k in new}
        problem, out, n, _ = _solve_with_restarts(problem, out.values, c.options)
        its += n
    unmodelled = {}
    if c.relief == "estimate":  # planes called flat: their along variance beyond the noise, for the covariance
        unmodelled = {k: e.excess2 for k, e in enumerate(ests) if k not in strength and e.dof_b > 0}
    return problem, out, its, applied, unmodelled


#: robust losses that give far points weight 0 (Tukey) start from the converged Huber fit at the same
#: scale (convex: one minimum), unless a warm start is given; Cauchy starts from the linear estimate (its
#: weights never reach 0; a Huber start loses a good warm start to 50% gross outliers)
_HARD_REDESCENDING = ("tukey",)
#: a point counts as kept by a robust loss when its IRLS weight is above this
_KEPT_WEIGHT = 0.1


def _few_inliers(problem: PairProblem, values, robust: RobustLoss, ids: list) -> bool:
    """True when fewer than half the points, or fewer than the model's minimum, keep an IRLS weight
    above _KEPT_WEIGHT (the minimum: 4 per plane; on no plane 8 without a plane, 2 with one; for an
    independent F, 8 in all): Status.FEW_INLIERS."""
    s = problem.frame.s
    final = problem.read(values)
    kept = robust.weight(problem.point_distances(final) / s) > _KEPT_WEIGHT
    if kept.sum() < 0.5 * len(kept):
        return True
    groups = {g: int(np.sum(robust.weight(d / s) > _KEPT_WEIGHT)) for g, d in problem.distances(final).items()}
    need = {"all": 8, "off": 8 if not ids else 2 if len(ids) == 1 else 0}
    need.update({k: 4 for k in range(len(ids))})
    return any(n < need.get(g, 0) for g, n in groups.items())


def _refine(problem: PairProblem, params0: dict, c: _Inputs) -> _Refined:
    values0 = problem.values(params0)
    robust = c.robust
    start = robust
    if robust is not None and robust.kind in _HARD_REDESCENDING and c.F0 is None and not c.H0:
        # a redescending loss from the linear start can give most points weight 0 and settle on
        # the few left (seen: 47 of 60 at weight 0, F error 7.8 px against 3.2 without a loss)
        start = RobustLoss("huber", robust.scale, robust.max_rounds, robust.tolerance)
    if start is not None:  # the first solve is already weighted, at the initial values
        problem = problem.replace(noise=problem.noise.reweighted(_weights(problem, values0, start)))
    # with relief and no robust loss, the first solve only has to be close enough for the relief
    # estimate (_relief finishes it at the caller's tolerance)
    loose = c.relief is not None and robust is None and c.options.max_iterations > _RELIEF_START_ITERATIONS
    first = replace(c.options, max_iterations=_RELIEF_START_ITERATIONS) if loose else c.options
    problem, out, iterations, history = _solve_with_restarts(problem, values0, first)
    if robust is not None:
        for loss in ((start, robust) if start is not robust else (robust,)):
            problem, out, its = _irls(problem, out, loss, c.options)
            iterations += its
        if out.status is not Status.NO_PROGRESS and _few_inliers(problem, out.values, robust, c.ids):
            out = replace(out, status=Status.FEW_INLIERS)
    relief = {pid: 0.0 for pid in c.ids} if not problem.model.independent else {}
    unmodelled = {}
    if c.relief is not None:
        problem, out, its, relief, unmodelled = _relief(problem, out, c, finish=loose)
        iterations += its
    sigma = c.sigma
    if sigma == "estimate":
        s = problem.frame.s
        sigma_n, groups = problem.model.sigma_estimate(problem.distances(problem.read(out.values), whitened=True),
                                                       c.ids)
        sigma = sigma_n / s
        problem = problem.replace(noise=problem.noise.scaled(sigma * s, groups))
        if c.priors:  # the balance of data and priors depends on sigma: solve again from here
            out = solve(problem.graph(), out.values, c.options)
            iterations += out.iterations
    return _Refined(problem, out, iterations, history, sigma, relief, unmodelled)


# -- 4. result ---------------------------------------------------------------------------------------

def _result(c: _Inputs, params0: dict, ref: _Refined) -> TwoViewResult:
    problem, out = ref.problem, ref.out
    frame, s = problem.frame, problem.frame.s
    final = problem.read(out.values)
    sigma_used = 1.0 if c.sigma == "estimate" else c.sigma
    prior_cost = 0.0
    if c.priors:
        prior_cost = 2.0 * (problem.graph().error(out.values) - problem.graph(with_priors=False).error(out.values)) \
            * (problem.noise.sigma / s) ** 2
    Fn, Hn = problem.FH(final)
    F, Hs = frame.F_to_pixels(Fn), [frame.H_to_pixels(H) for H in Hn]
    if not problem.model.independent and not c.priors and c.robust is None:
        # a joint model's objective is (16): the solver's first error is it at the initial values
        # (the gauge row is zero there)
        initial_cost = 2.0 * ref.history[0] * sigma_used**2
    else:
        initial_cost = float(np.sum((problem.point_distances(params0) / s) ** 2))
    residuals = problem.point_distances(final) / s
    final_cost = float(np.sum(residuals**2))
    robust_cost = float(np.sum(c.robust.rho(residuals))) if c.robust is not None else 0.0
    e2 = frame.e2_to_pixels(problem.model.epipole(final))  # F^T e2 = 0 exactly
    problem.data.release()  # the result keeps the points, not the residual terms' caches
    return TwoViewResult(
        F=F, H=dict(zip(c.ids, Hs)), e2=e2, labels=c.labels, inliers=np.ones(len(c.x1), bool), residuals=residuals,
        status=out.status, iterations=ref.iterations, initial_cost=initial_cost, final_cost=final_cost,
        cost_history=[2.0 * e * sigma_used**2 for e in ref.history], method=problem.model.method,
        parameterization=problem.model.parameterization, sigma=ref.sigma, prior_cost=prior_cost,
        robust_cost=robust_cost, relief=ref.relief, _state=Solution(problem, final, unmodelled=ref.unmodelled))


def _linear_result(c: _Inputs, F, Hs) -> TwoViewResult:
    residuals, cost = cost_terms(F, Hs, c.ids, c.x1, c.x2, c.labels)
    return TwoViewResult(
        F=F, H=dict(zip(c.ids, Hs)), e2=normalize_vector(left_null_vector(F)), labels=c.labels,
        inliers=np.ones(len(c.x1), bool), residuals=residuals, status=Status.LINEAR, iterations=0,
        initial_cost=cost, final_cost=cost, cost_history=[cost], method="linear", parameterization="reduced",
        sigma=1.0 if c.sigma == "estimate" else c.sigma, relief={}, _state=None)


def estimate_labelled(x1, x2, labels, *, method: str, sigma, parameterization: str, initial=None,
                      options: SolverOptions, priors=None, robust=None, relief=0.0, K1=None,
                      K2=None, degeneracy_test: bool = True) -> TwoViewResult:
    """``fhgraph.estimate`` with labels given, for checked (N, 2) pixel points, a valid method,
    parameterization and sigma (pixels or "estimate") and solver options (see :func:`fhgraph.estimate`);
    with intrinsics K1, K2 (3, 3) the calibrated estimate (:func:`estimate_calibrated`).
    ``degeneracy_test=False`` skips the test of one homography against F (for callers that already
    made it on the same matches: the rounds of automatic estimation, the refits of a robust F)."""
    if K1 is not None or K2 is not None:
        return estimate_calibrated(x1, x2, labels, K1=K1, K2=K2, method=method, sigma=sigma, initial=initial,
                                   options=options, priors=priors, robust=robust, relief=relief)
    c = _check(x1, x2, labels, method, sigma, parameterization, initial, options, priors, robust, relief,
               degeneracy_test)
    F0, Hs = _linear_estimates(c)
    if c.model is None:
        return _linear_result(c, F0, Hs)
    problem, params0 = _initialize(c, F0, Hs)
    return _result(c, params0, _refine(problem, params0, c))


def estimate_F_only(x1, x2, F0, options: SolverOptions) -> np.ndarray:
    """``estimate_labelled(x1, x2, all -1, method="separate", sigma=1.0, initial={"F": F0} (or None),
    degeneracy_test=False).F``: the same steps to the same F, without the rest of the result
    (residuals, costs, epipole; the refits of the robust front end use F alone). Raises as
    :func:`estimate_labelled` does."""
    c = _check(x1, x2, np.full(len(x1), -1), "separate", 1.0, "reduced", None if F0 is None else {"F": F0},
               options, None, None, 0.0, degeneracy_test=False)
    F0, Hs = _linear_estimates(c)
    problem, params0 = _initialize(c, F0, Hs)
    ref = _refine(problem, params0, c)
    Fn, _ = ref.problem.FH(ref.problem.read(ref.out.values))
    ref.problem.data.release()
    return ref.problem.frame.F_to_pixels(Fn)


def estimate_homography(x1, x2, *, method: str = "lm", sigma=1.0, initial=None, options=None) -> HomographyResult:
    """Estimate one homography x2 ~ H x1 from (N, 2) pixel matches, N >= 4.

    ``method="lm"``: normalized DLT, then Sampson LM (15) in a common-scale normalized frame;
    ``method="linear"``: the normalized DLT alone. ``initial``: optional (3, 3) warm start.
    """
    x1, x2 = chk.check_pair(x1, x2)
    method = chk.check_choice(method, "method", ("lm", "linear"))
    sigma = chk.check_sigma(sigma)
    opts = as_options(options)
    if len(x1) < 4:
        raise ValueError(f"x1, x2: a homography needs at least 4 point matches, got {len(x1)}")
    chk.check_noise_floor(x1, x2, sigma)
    for x, name in ((x1, "view 1"), (x2, "view 2")):
        if is_collinear(x):
            raise DegenerateError(f"the points are collinear in {name}: the homography is not determined")
    if design_rank(x1, x2, 2) < 8:
        raise DegenerateError(f"the {len(x1)} matches do not determine a homography (fewer than 4 in general "
                              "position, e.g. all but one collinear, or repeated points)")
    H0 = normalize_matrix(chk.check_matrix3(initial, "initial")) if initial is not None else dlt_homography(x1, x2)
    if method == "linear":
        res = np.sqrt(sampson_H(H0, x1, x2))
        cost = float(np.sum(res**2))
        return HomographyResult(H=H0, residuals=res, status=Status.LINEAR, iterations=0, initial_cost=cost,
                                final_cost=cost, cost_history=[cost], method="linear", sigma=sigma)
    frame = Frame.common_scale(x1, x2)
    x1n, x2n = frame.points(x1, x2)
    model, params = SingleHomography.initialize(Keys(), None, [frame.H_to_frame(H0)])
    data = PairData(x1=x1n, x2=x2n, labels=np.zeros(len(x1), int), plane_ids=[0], frame=frame)
    problem = PairProblem(data, model, ResidualNoise(sigma * frame.s), params)
    out = solve(problem.graph(), problem.values(params), opts)
    final = problem.read(out.values)
    H = frame.H_to_pixels(problem.FH(final)[1][0])
    res = np.sqrt(sampson_H(H, x1, x2))
    c0 = float(np.sum(sampson_H(H0, x1, x2)))
    data.release()  # the result keeps the points, not the residual terms' caches
    return HomographyResult(H=H, residuals=res, status=out.status, iterations=out.iterations, initial_cost=c0,
                            final_cost=float(np.sum(res**2)), cost_history=[2 * e * sigma**2 for e in out.history],
                            method="lm", sigma=sigma, _state=Solution(problem, final))


# -- calibrated cameras (K1, K2 known) -------------------------------------------------------------------

def _gric(residuals: np.ndarray, dims: np.ndarray, sigma: float, n_params: int) -> float:
    """Torr's GRIC (1998) of a model from per-match residuals (px), the dimension of the model's
    manifold per match (2 for a homography, 3 for F) and its number of parameters; a match has r = 4
    dimensions, lambda1 = ln 4, lambda2 = ln 4N, lambda3 = 2 (the robust cap 2 (r - d))."""
    cap = 2.0 * (4 - np.asarray(dims))
    r = np.abs(np.asarray(residuals, dtype=float))
    small = r < sigma * np.sqrt(cap)  # min(e, cap) without squaring r / sigma beyond it (overflow at tiny sigma)
    e = np.where(small, (np.where(small, r, 0.0) / sigma) ** 2, cap)
    return float(np.sum(e) + np.log(4.0) * np.sum(dims)
                 + np.log(4.0 * len(residuals)) * n_params)


#: a point on no plane takes part in the cheirality vote of a calibrated solution when its parallax (pixels, in
#: view 2, from the transfer of x1 by the infinite homography K2 R K1^-1) is above this many sigma
_DEPTH_SIGN_PARALLAX = 3.0


def _in_front(params: dict, ids: list, x1, x2, labels, K1, K2, sigma: float) -> float:
    """The smaller of: the fraction of each plane's points in front of both cameras (at depth
    1 / n_k^T m1 on their plane; the smallest over the planes), and the fraction of all voting points in
    front (every plane point, and the points on no plane whose parallax, the distance in view 2 between
    x2 and the infinite homography's transfer K2 R K1^-1 x1, exceeds _DEPTH_SIGN_PARALLAX sigma: below
    it the noise decides which side of the camera its triangulated depth falls; with none above it,
    all of them vote). The points on no plane thus weigh by their number: without planes they decide
    alone, with planes a few wrong matches near their epipolar lines (they triangulate on either side)
    cannot veto a solution that puts every plane in front. (Requiring half of the points on no plane
    in front on their own made every solution invalid, a DegenerateError, on 10 of 89 Corridor pairs with
    K and labels=None: SIFT matches, and corner tracks with 30% wrong matches, where 1-6 wrong matches
    were left on no plane.)"""
    R, t = params["R"], params["t"]
    m1 = np.column_stack([x1, np.ones(len(x1))]) @ np.linalg.inv(K1).T
    m2 = np.column_stack([x2, np.ones(len(x2))]) @ np.linalg.inv(K2).T
    fracs, front, voters = [], 0, 0
    off = labels < 0
    if off.any():
        z1, z2 = ess.triangulate_depths(R, t, m1[off], m2[off])
        y = (K2 @ R @ m1[off].T).T
        with np.errstate(divide="ignore", invalid="ignore"):
            parallax = np.hypot(*(y[:, :2] / y[:, 2:3] - x2[off]).T)
        sure = (parallax > _DEPTH_SIGN_PARALLAX * sigma) | ~np.isfinite(parallax)  # x1 mapped to infinity votes
        if not sure.any():
            sure[:] = True
        front += int(np.sum(((z1 > 0) & (z2 > 0))[sure]))
        voters += int(sure.sum())
    for pid, n in zip(ids, params["n"]):
        m = m1[labels == pid]
        z1 = 1.0 / (m @ n)
        X2 = (z1[:, None] * m) @ R.T + t
        ok = (z1 > 0) & (X2[:, 2] > 0)
        fracs.append(float(np.mean(ok)))
        front += int(ok.sum())
        voters += len(ok)
    if voters:
        fracs.append(front / voters)
    return float(min(fracs)) if fracs else 1.0


def with_pose(res: TwoViewResult, params: dict, ids: list) -> TwoViewResult:
    R, t = np.asarray(params["R"]), np.asarray(params["t"])
    return replace(res, E=ess.skew(t) @ R, R=R, t=t, n=dict(zip(ids, [np.asarray(n) for n in params["n"]])))


def _nearest_decomposition(H, R, t, K1, K2, x1, x2) -> np.ndarray:
    """n of the decomposition of H (points in front where any is) closest to the pose (R, t)."""
    sols = ess.decompose_homography(H, K1, K2, x1, x2) or ess.decompose_homography(H, K1, K2)
    sols = [s for s in sols if s[1] is not None] or [(R, t, np.zeros(3))]
    gap = [ess.rotation_angle_deg(R, Rs) + ess.angle_deg(t, ts) for Rs, ts, _ in sols]
    return sols[int(np.argmin(gap))][2]


#: the rotation-only model must fit half of the matches within this bound of (15) over sigma^2 (chi2_2 at 99%)
_ROTATION_FIT = chi2_quantile(0.99, 2)


def _rotation_only(c: _Inputs, frame: Frame, K1n, K2n):
    """(problem, initial params, refined) of the rotation-only model on every point, or None when the
    points do not determine a homography."""
    x1, x2 = c.x1, c.x2
    if len(x1) < 4 or is_collinear(x1) or is_collinear(x2) or design_rank(x1, x2, 2) < 8:
        return None
    x1n, x2n = frame.points(x1, x2)
    data = PairData(x1=x1n, x2=x2n, labels=np.zeros(len(x1), int), plane_ids=[0], frame=frame)
    model, params = RotationOnly.initialize(Keys(), None, [frame.H_to_frame(dlt_homography(x1, x2))], K1=K1n, K2=K2n)
    sigma_used = 1.0 if c.sigma == "estimate" else c.sigma
    problem = PairProblem(data, model, ResidualNoise(sigma_used * frame.s), params)
    cr = replace(c, priors=(), ids=[0], relief=None)
    return problem, params, _refine(problem, params, cr)


def _rotation_result(c: _Inputs, problem: PairProblem, params0: dict, ref: _Refined) -> TwoViewResult:
    problem, out = ref.problem, ref.out
    s = problem.frame.s
    final = problem.read(out.values)
    H = problem.frame.H_to_pixels(problem.FH(final)[1][0])
    residuals = problem.point_distances(final) / s
    sigma_used = 1.0 if c.sigma == "estimate" else c.sigma
    problem.data.release()
    return TwoViewResult(
        F=None, H={pid: H for pid in c.ids}, e2=None, labels=c.labels, inliers=np.ones(len(c.x1), bool),
        residuals=residuals, status=Status.ROTATION_ONLY, iterations=ref.iterations,
        initial_cost=float(np.sum((problem.point_distances(params0) / s) ** 2)), final_cost=float(np.sum(residuals**2)),
        cost_history=[2.0 * e * sigma_used**2 for e in ref.history], method="joint", parameterization="calibrated",
        sigma=ref.sigma, robust_cost=float(np.sum(c.robust.rho(residuals))) if c.robust is not None else 0.0,
        R=final["R"], n={}, _state=Solution(problem, final))


def _objective(res: TwoViewResult, robust) -> float:
    return (res.robust_cost if robust is not None else res.final_cost) + res.prior_cost


def _same_pose(a: TwoViewResult, b: TwoViewResult) -> bool:
    return ess.rotation_angle_deg(a.R, b.R) < 1e-4 and ess.angle_deg(a.t, b.t) < 1e-4


def estimate_calibrated(x1, x2, labels, *, K1, K2, method: str, sigma, initial=None, options: SolverOptions,
                        priors=None, robust=None, relief=0.0) -> TwoViewResult:
    """``fhgraph.estimate`` with known intrinsics K1, K2 (3, 3) and labels given.

    "joint": the :class:`fhgraph.graph.models.Calibrated` model (R, t, n_k) refined on the Sampson
    errors (14), (15), from the pose of the linear F (E = K2^T F K1 projected, the cheirality-consistent
    one of its four decompositions, n_k by least squares) and, with one plane or few points off the
    planes, from each decomposition of the largest plane's homography with every point in front;
    the refined solution with every point set in front of both cameras and the lowest cost wins.
    A rotation-only fit (:class:`fhgraph.graph.models.RotationOnly`) replaces it when its GRIC is
    lower (``Status.ROTATION_ONLY``); one plane and no point off it gives ``Status.PLANAR_AMBIGUOUS``
    with the other decomposition in ``alternatives``. "separate": E refined alone on all points
    (the calibrated model without planes), each H_k by Sampson LM on its points, n_k from its
    decomposition nearest to (R, t). "linear": the 8-point F and the DLT H_k, then the decompositions.
    """
    K1 = chk.check_intrinsics(K1 if K1 is not None else K2, "K1")
    K2 = chk.check_intrinsics(K2 if K2 is not None else K1, "K2")
    labels = chk.check_labels(labels, len(x1))
    _, ids = _check_planes(x1, x2, labels, sigma)
    if not ids and len(x1) < 5:
        raise ValueError(f"x1, x2: {len(x1)} point(s) on no plane; E needs at least 5 points when no plane is labelled")
    priors = _check_priors(priors, method)
    if any(isinstance(p, EpipolePrior) for p in priors):
        raise ValueError("priors: an EpipolePrior is not supported with K1, K2 (the epipole is K2 t); use a "
                         "HomographyPrior or no prior")
    robust = _check_robust(robust, method)
    relief = _check_relief(relief, method, ids)
    F0, H0 = _parse_initial(initial, ids)
    model = Calibrated if method != "linear" else None
    c = _Inputs(x1, x2, labels, ids, method, model, sigma, options, priors, robust, relief, F0, H0)
    Hs = [c.H0[pid] if pid in c.H0 else dlt_homography(x1[labels == pid], x2[labels == pid]) for pid in ids]
    if F0 is None:
        try:
            F0 = _initial_F(x1, x2, labels, ids, Hs) if (len(x1) >= 8 or ids) else None
        except DegenerateError:
            F0 = None
    n_off = int(np.sum(labels < 0))
    if method == "linear":
        if F0 is None:
            raise DegenerateError("no epipole can be found: the linear method needs at least 8 points or a plane "
                                  "with 2 points off it; use method='joint'")
        R, t, _ = ess.select_pose(ess.essential_from_F(F0, K1, K2), x1, x2, K1, K2)
        n = [_nearest_decomposition(H, R, t, K1, K2, x1[labels == pid], x2[labels == pid]) for pid, H in zip(ids, Hs)]
        return with_pose(_linear_result(c, F0, Hs), {"R": R, "t": t, "n": n}, ids)
    frame = Frame.common_scale(x1, x2)
    x1n, x2n = frame.points(x1, x2)
    K1n, K2n = frame.T1 @ K1, frame.T2 @ K2
    sigma_used = 1.0 if sigma == "estimate" else sigma
    if method == "separate":
        if len(x1) < 8:
            raise ValueError(f"x1, x2: {len(x1)} points; the separate E needs at least 8")
        cE = replace(c, labels=np.full(len(x1), -1), ids=[], priors=(), relief=None)
        dataE = PairData(x1=x1n, x2=x2n, labels=cE.labels, plane_ids=[], frame=frame)
        F_lin = eight_point(x1, x2)
        mE, pE = Calibrated.initialize(Keys(), frame.F_to_frame(F_lin), [], K1=K1n, K2=K2n, x1=x1n, x2=x2n)
        resE = _result(cE, pE, _refine(PairProblem(dataE, mE, ResidualNoise(sigma_used * frame.s), pE), pE, cE))
        Hr = {pid: estimate_homography(x1[labels == pid], x2[labels == pid], sigma=sigma_used, options=options).H
              for pid in ids}
        R, t = resE._state.params["R"], resE._state.params["t"]
        n = [_nearest_decomposition(Hr[pid], R, t, K1, K2, x1[labels == pid], x2[labels == pid]) for pid in ids]
        residuals, cost = cost_terms(resE.F, [Hr[pid] for pid in ids], ids, x1, x2, labels)
        _, cost0 = cost_terms(F_lin, Hs, ids, x1, x2, labels)  # (16) at the linear estimates, as final_cost
        res = replace(resE, H=Hr, labels=labels, residuals=residuals, initial_cost=cost0, final_cost=cost,
                      method="separate")
        return with_pose(res, {"R": R, "t": t, "n": n}, ids)
    # joint
    data = PairData(x1=x1n, x2=x2n, labels=labels, plane_ids=ids, frame=frame)
    Hn = [frame.H_to_frame(H) for H in Hs]
    cands = []
    if F0 is not None:
        cands.append(Calibrated.initialize(Keys(), frame.F_to_frame(F0), Hn, K1=K1n, K2=K2n, x1=x1n, x2=x2n))
    if ids and (F0 is None or len(ids) == 1 or n_off < 8):
        sizes = [int(np.sum(labels == pid)) for pid in ids]
        k0 = int(np.argmax(sizes))
        m = labels == ids[k0]
        for R, t, n in ess.decompose_homography(Hs[k0], K1, K2, x1[m], x2[m]):
            if t is not None:
                cands.append(Calibrated.from_pose(Keys(), R, t, Hn, K1=K1n, K2=K2n, normals={k0: n}))
    found = []  # (in front fraction, objective, result)
    for model_c, params_c in cands:
        problem = PairProblem(data, model_c, ResidualNoise(sigma_used * frame.s), params_c, priors)
        ref = _refine(problem, params_c, c)
        final = ref.problem.read(ref.out.values)
        res = with_pose(_result(c, params_c, ref), final, ids)
        if not any(_same_pose(res, r) for _, _, r in found):
            found.append((_in_front(final, ids, x1, x2, labels, K1, K2, res.sigma), _objective(res, robust), res))
    valid = sorted([f for f in found if f[0] >= 0.5], key=lambda f: f[1])
    rot = _rotation_only(c, frame, K1n, K2n)
    if rot is not None:
        rot_res = _rotation_result(c, *rot)
        s_g = rot_res.sigma if sigma == "estimate" else sigma
        if valid:
            best = valid[0][2]
            s_g = best.sigma if sigma == "estimate" else sigma
            dims = np.where(labels < 0, 3, 2)
            # a rotation wins by GRIC only when it explains the matches at the noise: at least half of them
            # within the 99% bound of (15) (when the labels hold gross errors both fits can be bad, and the
            # lower GRIC of two bad fits says nothing about the motion)
            rot_wins = _gric(rot_res.residuals, np.full(len(x1), 2), s_g, 3) < \
                _gric(best.residuals, dims, s_g, 5 + 3 * len(ids)) and \
                float(np.median(rot_res.residuals**2)) <= s_g**2 * _ROTATION_FIT
        else:  # no calibrated solution: the rotation, if it explains the matches at the noise (as above)
            rot_wins = sigma == "estimate" or float(np.median(rot_res.residuals**2)) <= s_g**2 * _ROTATION_FIT
        if rot_wins:
            return rot_res
    if not valid:
        if found:
            raise DegenerateError("every calibrated solution puts more than half of all the points, or of some "
                                  "plane's points, behind a camera: the labels or the intrinsics are inconsistent "
                                  "with the matches")
        raise DegenerateError("no pose can be found: F is not determined (fewer than 8 points and no plane with 2 "
                              "points off it) and the matches are not a pure rotation")
    best = valid[0][2]
    if len(ids) == 1 and n_off == 0:
        return replace(best, status=Status.PLANAR_AMBIGUOUS, alternatives=[f[2] for f in valid[1:]])
    return best
