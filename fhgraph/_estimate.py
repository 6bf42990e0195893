"""``fhgraph.estimate``: F and plane homographies from labelled matches, jointly or separately."""

from __future__ import annotations

import dataclasses

import numpy as np

from . import _checks as chk
from ._errors import DegenerateError
from ._graph import PairProblem
from ._solve import Status, solve
from .geometry import (
    algorithm1,
    common_scale_transforms,
    dlt_homography,
    eight_point,
    left_null_vector,
    normalize_matrix,
    normalize_vector,
    reduced_to_full,
    sampson_F,
    sampson_H,
    skew,
    to_homogeneous,
)
from .options import SolverOptions, as_options
from .robust import RobustLoss
from .result import TwoViewResult

__all__ = ["estimate", "plane_parallax_F", "split_labels"]

METHODS = ("joint", "separate", "linear")
PARAMETERIZATIONS = ("reduced", "full")


def split_labels(labels: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """(mask of points on no plane, sorted plane ids)."""
    return labels < 0, sorted(int(k) for k in np.unique(labels[labels >= 0]))


def plane_parallax_F(H: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """F = [e2]_x H from a plane's H and >= 2 points off that plane (H&Z Sec. 13.3, plane + parallax).

    Each off-plane match gives a line x2 x (H x1) through e2; e2 is their least-squares meet.
    """
    lines = np.cross(to_homogeneous(x2), to_homogeneous(x1) @ H.T)
    norms = np.linalg.norm(lines, axis=1)
    keep = norms > 1e-12 * max(float(norms.max(initial=0.0)), 1e-300)
    if keep.sum() < 2:  # matches that H maps exactly carry no parallax
        return None
    _, _, Vt = np.linalg.svd(lines[keep] / norms[keep, None], full_matrices=False)
    return normalize_matrix(skew(Vt[-1]) @ H)


def _line_distances(x: np.ndarray, pos: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per group g (points with pos == g, counts n): the RMS distance of its points (x, (N, 2)) to
    their centroid along the group's principal direction and across it (to its best line)."""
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
    along, across = _line_distances(np.concatenate([x1[on], x2[on]]), np.concatenate([pos, pos + G]),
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


def _design_rank(x1: np.ndarray, x2: np.ndarray, rows: int) -> int:
    """Numerical rank (relative 1e-9) of the Hartley-normalized linear system of x2^T F x1 = 0
    (rows == 1, N x 9) or of x2 ~ H x1 (rows == 2, 2N x 9)."""
    from .geometry import hartley_transform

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


def _check_determined(x1, x2, labels, ids: list, method: str):
    off = labels < 0
    n_off, n = int(off.sum()), len(x1)
    if not ids and n < 8:
        raise ValueError(f"x1, x2: {n} point(s) on no plane; F needs at least 8 points when no plane is labelled")
    if len(ids) == 1 and n_off < 2:
        raise DegenerateError(
            f"all points but {n_off} lie on plane {ids[0]}: F is not determined (it needs at least 2 points "
            "off the plane, or a second plane); the homography still is: use "
            "fhgraph.estimate_homography(x1, x2) for it alone")
    if method != "joint" or not ids:
        # F from the epipolar constraints of all points: needs an 8-dimensional row space
        rank = _design_rank(x1, x2, 1)
        if rank < 8 and not (method == "joint" and len(ids) >= 1):
            raise DegenerateError(
                f"no epipole can be found: the {n} matches give only {rank} independent epipolar equations "
                "(F needs 8): too few distinct matches, repeated points, or all points on one plane (then "
                "label them as a plane and use fhgraph.estimate_homography)"
                + (f"; the points off plane {ids[0]} seem to lie on it" if len(ids) == 1 else ""))
    if method != "joint":  # each H alone from its own points (the joint H also borrows from F)
        for pid in ids:
            m = labels == pid
            if _design_rank(x1[m], x2[m], 2) < 8:
                raise DegenerateError(
                    f"plane {pid}: its {int(m.sum())} points do not determine a homography (fewer than 4 in "
                    "general position, e.g. all but one collinear); use method='joint' with points off the "
                    "plane, or add points that span the plane")


def _initial_F(x1, x2, labels, ids, Hs, fallback_only=False):
    """The 8-point F on all points when at least 8 lie on no plane; otherwise the best, by the Sampson
    cost (14) on all points, of the 8-point F and the plane-plus-parallax F of each plane."""
    cands = []
    if len(x1) >= 8 and not fallback_only:
        cands.append(eight_point(x1, x2))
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


#: a solve that takes more iterations than this is restarted from its end (see estimate), at most
#: _MAX_RESTARTS times; well-conditioned problems take 3-6 iterations
_RESTART_AFTER = 30
_MAX_RESTARTS = 10


def _initial_params(Fn, Hn, method: str, parameterization: str):
    """(parameter set, zero row j) of a PairProblem from F and H_k in the normalized frame (Algorithm 1)."""
    if method == "joint":
        e, j, R, vs = algorithm1(Fn / np.linalg.norm(Fn), [H / np.linalg.norm(H) for H in Hn])
        if parameterization == "full":
            A, vbars = reduced_to_full(e, R, vs, j)
            return {"e": e, "A": A, "v": vbars}, j
        return {"e": e, "R": R, "v": vs}, j
    e, j, R, _ = algorithm1(Fn / np.linalg.norm(Fn), [])
    return {"e": e, "R": R, "h": [(H / np.linalg.norm(H)).ravel() for H in Hn]}, j


def _cost_terms(F, Hs, ids, x1, x2, labels):
    """Per-point residuals (pixels) and their cost (16), from pixel-frame F, H."""
    res = np.zeros(len(x1))
    off = labels < 0
    if off.any():
        res[off] = np.sqrt(sampson_F(F, x1[off], x2[off]))
    for pid, H in zip(ids, Hs):
        m = labels == pid
        res[m] = np.sqrt(sampson_H(H, x1[m], x2[m]))
    return res, float(np.sum(res**2))


def estimate(x1, x2, labels, *, method: str = "joint", sigma=1.0, parameterization: str = "reduced",
             initial=None, options=None, priors=None, robust=None, detection=None, rng=None) -> TwoViewResult:
    """Estimate F and the homography H_k of every labelled plane from point matches.

    Args:
        x1, x2: (N, 2) pixel coordinates in views 1 and 2 (OpenCV's (N, 1, 2) and float32 accepted);
            row i of one matches row i of the other.
        labels: (N,) integers: -1 = the point lies on no known plane, k >= 0 = on plane k (ids need
            not be contiguous). ``None``: find outliers and planes from the matches (robust F,
            :func:`fhgraph.detect_planes`, joint refinement, re-assignment by model selection; see
            :mod:`fhgraph._auto` for the thresholds); the result's ``labels`` are then -1 for points on
            no plane and for outliers, and ``inliers`` is False for outliers.
        method: "joint" (the paper's SIMU: cost (16) over e2, R, v_k), "separate" (its LM: F by
            Sampson LM on all points, each H_k by Sampson LM on its own points) or "linear" (its
            NORM: normalized 8-point F with rank 2 enforced, normalized DLT for each H_k).
        sigma: noise standard deviation in pixels (isotropic, per coordinate, both images), or
            "estimate": the a posteriori sigma^2 = final_cost / dof with dof = N_off + 2 sum_k N_k -
            (7 + 3n) (joint); for "separate" each model gets its own, cost / (N - 7) for F (on all
            points) and cost / (2 N_k - 8) for H_k; ``result.sigma`` is then the joint or F value.
            With labels=None, "estimate" measures the noise level before any threshold is set: the
            robust scale of the Sampson distances to a robust F (:func:`fhgraph._auto.robust_sigma`),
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
        detection: with labels=None, a :class:`fhgraph.PlaneDetectionOptions` or dict (also
            ``level`` and ``min_points`` of the detection are taken from it when given there).
        rng: with labels=None, the random generator of the plane detection (numpy Generator, int
            seed, or None for seed 0, so that the default call is reproducible).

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
    if labels is None:
        return _estimate_auto(x1, x2, method=method, sigma=sigma, parameterization=parameterization,
                              initial=initial, options=opts, priors=priors, robust=robust, detection=detection,
                              rng=chk.as_rng(0 if rng is None else rng))
    if detection is not None:
        raise ValueError("detection: only used with labels=None (automatic plane and outlier detection)")
    if rng is not None:
        raise ValueError("rng: only used with labels=None (the plane detection is random; with labels given "
                         "the estimate is deterministic)")
    labels = chk.check_labels(labels, len(x1))
    off, ids = _check_planes(x1, x2, labels, sigma)
    _check_determined(x1, x2, labels, ids, method)
    if priors is not None and not isinstance(priors, (list, tuple)):
        raise TypeError(f"priors: expected a list of fhgraph prior objects, got {type(priors).__name__}")
    priors = list(priors or [])
    for p in priors:
        if not hasattr(p, "factors"):
            raise TypeError(f"priors: expected fhgraph prior objects, got {type(p).__name__}")
    if priors and method == "linear":
        raise ValueError("priors: the linear method takes no priors; use method='joint' or 'separate'")
    if robust is not None and not isinstance(robust, RobustLoss):
        raise TypeError(f"robust: expected a fhgraph.RobustLoss or None, got {type(robust).__name__}")
    if robust is not None and method == "linear":
        raise ValueError("robust: the linear method takes no robust loss; use method='joint' or 'separate'")

    F0, H0 = _parse_initial(initial, ids)
    Hs_lin = [H0[pid] if pid in H0 else dlt_homography(x1[labels == pid], x2[labels == pid]) for pid in ids]
    if method == "linear":
        F_lin = eight_point(x1, x2) if len(x1) >= 8 else _initial_F(x1, x2, labels, ids, Hs_lin, True)
        F_lin = normalize_matrix(F0) if F0 is not None else F_lin
        return _linear_result(F_lin, Hs_lin, ids, x1, x2, labels, 1.0 if sigma == "estimate" else sigma)

    if F0 is None:
        F0 = eight_point(x1, x2) if method == "separate" and len(x1) >= 8 else \
            _initial_F(x1, x2, labels, ids, Hs_lin)
    T1, T2, s = common_scale_transforms(x1, x2)
    iT1, iT2 = np.linalg.inv(T1), np.linalg.inv(T2)
    x1n = (to_homogeneous(x1) @ T1.T)[:, :2]
    x2n = (to_homogeneous(x2) @ T2.T)[:, :2]
    Fn = iT2.T @ F0 @ iT1
    Hn = [T2 @ H @ iT1 for H in Hs_lin]
    params, j = _initial_params(Fn, Hn, method, parameterization)
    sigma_used = 1.0 if sigma == "estimate" else sigma
    problem = PairProblem(x1=x1n, x2=x2n, labels=labels, plane_ids=ids, sigma=sigma_used * s, method=method,
                          parameterization=parameterization, j=j, gauge=params, T1=T1, T2=T2,
                          priors=priors)
    values0 = problem.values(params)
    if robust is not None:  # the first solve is already weighted, at the initial values
        problem.weights = {key: np.sqrt(robust.weight(d)) for key, d in _point_distances(problem, values0, s).items()}
    out = solve(problem.graph(), values0, opts)
    iterations, history = out.iterations, list(out.history)
    for _ in range(_MAX_RESTARTS):
        if out.iterations <= _RESTART_AFTER:
            break
        # A slow solve crawls along a curved valley (seen with the epipole near infinity, where LM's
        # damping stays high): the parameters are derived afresh from the current F and H (Algorithm 1:
        # the same F and H, a new zero row j, the gauge anchored here) and LM starts again; the restart
        # is kept when it lowers the cost.
        Fc, Hc = problem.FH(problem.read(out.values))
        params_c, j_c = _initial_params(Fc, Hc, method, parameterization)
        cand = dataclasses.replace(problem, j=j_c, gauge=params_c)
        cand._terms = problem._terms  # the same points: the residual terms do not depend on j
        out_c = solve(cand.graph(), cand.values(params_c), opts)
        iterations += out_c.iterations
        better = out_c.history[-1] < out.history[-1] * (1.0 - 1e-12)
        if better or (out_c.status == Status.CONVERGED and out_c.history[-1] <= out.history[-1] * (1.0 + 1e-12)):
            problem, out = cand, out_c  # lower, or as low and converged (the earlier run hit the limit)
            history += out_c.history[1:]
        if not better:
            break
    if robust is not None:
        out, its = _irls(problem, out, robust, s, opts)
        iterations += its
    if sigma == "estimate":
        sigma, sig_models = _estimate_sigma(problem, out.values, ids, s)
        problem.sigma = sigma * s
        problem.model_sigmas = sig_models
        if priors:  # the balance of data and priors depends on sigma: solve again from here
            out = solve(problem.graph(), out.values, opts)
            iterations += out.iterations
    final = problem.read(out.values)
    prior_cost = 0.0
    if priors:
        graph = problem.graph()
        prior_cost = 2.0 * (graph.error(out.values) - problem.graph(with_priors=False).error(out.values)) * \
            (problem.sigma / s) ** 2

    def to_pixels(p):
        Fn_, Hn_ = problem.FH(p)
        return normalize_matrix(T2.T @ Fn_ @ T1), [normalize_matrix(iT2 @ H @ T1) for H in Hn_]

    F, Hs = to_pixels(final)
    if method == "joint" and not priors and robust is None:
        # the solver's first error is (16) at the initial values (the gauge row is zero there)
        initial_cost = 2.0 * history[0] * sigma_used**2
    else:
        initial_cost = float(np.sum(_point_residuals(problem, params, s) ** 2))
    residuals = _point_residuals(problem, final, s)
    final_cost = float(np.sum(residuals**2))
    robust_cost = float(np.sum(robust.rho(residuals))) if robust is not None else 0.0
    # F^T e2 = 0 exactly for e2 = T2^-1 e of the parameters (F = T2^T [e]_x A T1)
    e2 = normalize_vector(iT2 @ final["e"])
    problem.release()  # the result keeps the points, not the residual terms' caches
    state = {"problem": problem, "params": final, "T1": T1, "T2": T2, "s": s, "cov_scale": 1.0}
    return TwoViewResult(
        F=F, H=dict(zip(ids, Hs)), e2=e2, labels=labels, inliers=np.ones(len(x1), bool), residuals=residuals,
        status=out.status, iterations=iterations, initial_cost=initial_cost, final_cost=final_cost,
        cost_history=[2.0 * c * sigma_used**2 for c in history], method=method,
        parameterization=parameterization if method == "joint" else "reduced", sigma=sigma,
        prior_cost=prior_cost, robust_cost=robust_cost, _state=state)


def _point_distances(problem, values, s) -> dict:
    """Per point Sampson distances (pixels) of each factor's points, keyed like problem.weights."""
    return {key: d / s for key, d in problem.distances(problem.read(values)).items()}


def _point_residuals(problem, params, s) -> np.ndarray:
    """Per point, in pixels, the Sampson distance of the term it contributes to the cost (16): F's
    (14) for a point on no plane, its plane's (15) otherwise."""
    d = problem.distances(params)
    off, planes = problem.masks()
    res = np.empty(len(off))
    if "off" in d:
        res[off] = d["off"]
    elif "all" in d:
        res[off] = d["all"][off]
    for k, m in enumerate(planes):
        res[m] = d[k]
    return res / s


def _irls(problem, out, robust, s, opts):
    """Iteratively reweighted solves until the per-point weights settle; returns (output, iterations)."""
    its = 0
    for _ in range(robust.max_rounds):
        w = {key: np.sqrt(robust.weight(d)) for key, d in _point_distances(problem, out.values, s).items()}
        change = max((np.abs(w[k] - problem.weights[k]).max() if k in problem.weights else np.inf) for k in w)
        problem.weights = w
        if change < robust.tolerance:
            break
        out = solve(problem.graph(), out.values, opts)
        its += out.iterations
    return out, its


def _estimate_auto(x1, x2, *, method, sigma, parameterization, initial, options, priors, robust, detection, rng):
    """labels=None: detection + joint refinement + re-assignment; full-length labels and inliers."""
    from dataclasses import replace

    from ._auto import estimate_auto

    if initial is not None:
        raise ValueError("initial: not supported with labels=None")
    if method == "linear" and robust is not None:
        raise ValueError("robust: the linear method takes no robust loss; use method='joint' or 'separate'")
    if sigma == "estimate":  # from the matches themselves, before any threshold is set
        from ._auto import robust_sigma

        sigma = robust_sigma(x1, x2, detection=detection)
    r, labels, inl = estimate_auto(x1, x2, estimate_fn=estimate, sigma=sigma, detection=detection, rng=rng,
                                   method=method, parameterization=parameterization, options=options,
                                   priors=priors, robust=robust)
    ids = sorted(r.H)
    residuals, _ = _cost_terms(r.F, [r.H[k] for k in ids], ids, x1, x2, labels)
    return replace(r, labels=labels, inliers=inl, residuals=residuals)


def _estimate_sigma(problem, values, ids, s):
    """A posteriori sigma (pixels) and, for separate estimates, per-model sigmas (normalized frame)."""
    d = problem.distances(problem.read(values))
    n = len(ids)
    sizes = [len(d[k]) for k in range(n)]
    if problem.method == "joint":
        cost = sum(float(np.sum(r**2)) for r in d.values())
        dof = len(d.get("off", ())) + 2 * sum(sizes) - (7 + 3 * n)
        if dof <= 0:
            raise ValueError(f"sigma='estimate': no redundancy ({dof} degrees of freedom); pass sigma in pixels")
        return float(np.sqrt(cost / dof)) / s, {}
    dof_F = len(problem.x1) - 7
    if dof_F <= 0:
        raise ValueError("sigma='estimate': F has no redundancy (N - 7 <= 0); pass sigma in pixels")
    sig_F = float(np.sqrt(np.sum(d["all"] ** 2) / dof_F))
    models = {"F": sig_F}
    for k, (pid, size) in enumerate(zip(ids, sizes)):
        dof = 2 * size - 8
        if dof <= 0:
            raise ValueError(f"sigma='estimate': plane {pid} has no redundancy (2 N_k - 8 <= 0); pass sigma in pixels")
        models[k] = float(np.sqrt(np.sum(d[k] ** 2) / dof))
    return sig_F / s, models


def _linear_result(F, Hs, ids, x1, x2, labels, sigma) -> TwoViewResult:
    residuals, cost = _cost_terms(F, Hs, ids, x1, x2, labels)
    return TwoViewResult(
        F=F, H=dict(zip(ids, Hs)), e2=normalize_vector(left_null_vector(F)), labels=labels,
        inliers=np.ones(len(x1), bool), residuals=residuals, status=Status.LINEAR, iterations=0,
        initial_cost=cost, final_cost=cost, cost_history=[cost], method="linear", parameterization="reduced",
        sigma=sigma, _state=None)
