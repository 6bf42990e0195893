"""Many view pairs in one graph: :class:`ViewGraph`.

Each pair (i, j) keeps its own variables (e2, R, v_k: the joint two-view model, keys of pair index
p), its own data factors and gauge prior. With ``links`` (``optimize(links=...)``) the pairs are tied by:

* **homography composition** - for views i < j < k whose three pairs are in the graph and a plane q
  labelled in all three: H_ik x ~ H_jk H_ij x for the plane's points x of view i, residual in view
  k in pixels with isotropic ``link_sigma`` (default: the graph's sigma). It is a constraint between
  the pairs' models, not a new measurement;
* **epipolar transfer** - for tracks seen in views i < j < k: the point predicted in view k from
  views i and j, (F_ik x_i) x (F_jk x_j), against the observed x_k, pixels, noise ``sigma`` (as
  GTSAM's TransferFactor), each point whitened for the noise of all three observations (to first
  order, with weights fixed at the per-pair estimates: near-parallel epipolar lines amplify noise).
  Used only where the three camera centres are far from collinear: when the epipoles of views i
  and j in view k are less than ``min_transfer_angle`` degrees apart (seen from a pinhole of focal
  length equal to the image extent), the triplet is skipped and reported in
  ``ViewGraphResult.skipped`` (forward motion along a corridor is the typical case);
* **relative-pose composition** (``ViewGraph(K=...)``: calibrated pairs, link type "pose") - for
  views i < j < k: R_ik = R_jk R_ij and t_ik in the plane of R_jk t_ij and t_jk (the composed
  translation for some scales), angles with noise ``link_sigma`` / f radians, f the mean focal length
  of the three views (:func:`fhgraph.graph.links.pose_composition_factor`).

Weighting. Each image observation enters every pair that uses it, so the pairwise data terms count
it up to (track length - 1) times, which makes the linked covariances too small. With m the mean,
over the pair's two views, of the number of pairs of the graph that contain the track's observation
(needs ``tracks``), the residual of a point in a pair is scaled by sqrt(w):

* ``weighting="none"``: w = 1, every pair counted fully (the plain sum of the per-pair costs);
* ``weighting="split"``: w = 1 / m, each observation's information divided among its pairs;
* ``weighting="track"``: w = 2 / (m + 1) (= 2 / L for a track seen in L views of an all-pairs graph;
  1 for a single pair).

Measured by Monte Carlo (transfers of plane points, homography links): the ratio of the empirical
to the predicted transfer variance is 1.83 with "none" (overconfident), 0.65 with "split" (too
cautious) and 0.96 with "track" (NEES 1.90 for 2 dof) on the all-pairs graph of 4 views with 200
noise draws of ``benchmarks/bench_viewgraph.py``; 1.69 / 2.85, 0.61 / 0.61 and 0.89 / 1.01 on
all-pairs graphs of 4 / 6 views with 60-100 draws (the note of issue 5). The weights change the
estimate only slightly (the points are reweighted, not removed).

Elimination: GTSAM's COLAMD ordering on the sparse graph; pairs only share factors with pairs of
common triplets, so the cost grows about linearly with the number of pairs for a sequence. The
Levenberg-Marquardt loop over the linked graph runs in Python (``graph.solve.solve(driver="python")``,
GTSAM's algorithm and iterates): inside GTSAM's optimizer every Python factor call would get a copy
of all the graph's variables, which made one iteration cost factors x variables.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gtsam
import numpy as np

from . import _checks as chk
from .graph import links as lnk
from .graph.solve import SolveOutput, solve
from .options import as_options
from .errors import DegenerateError
from .refine import cost_terms, estimate_labelled, with_pose
from .results import Status, TwoViewResult
from .uncertainty import Solution

__all__ = ["ViewGraph", "ViewGraphResult"]


@dataclass
class _Pair:
    i: int
    j: int
    x1: np.ndarray
    x2: np.ndarray
    labels: np.ndarray
    tracks: np.ndarray | None
    priors: list


@dataclass
class LinkedGraph:
    """Picklable description of a linked graph: the pairs' problems and the links (arrays only)."""

    problems: list
    params: list
    composition: list = field(default_factory=list)  # (p_ij, k_ij, p_jk, k_jk, p_ik, k_ik, x (M, 2))
    transfer: list = field(default_factory=list)  # (p_ik, p_jk, xi, xj, xk, W)
    pose: list = field(default_factory=list)  # (p_ij, p_jk, p_ik, sigma in radians)
    link_sigma: float = 1.0
    sigma: float = 1.0
    triplets: dict = field(default_factory=lambda: {"homography": [], "transfer": [], "pose": []})  # (i, j, k)

    def link_rms(self, values: gtsam.Values) -> dict:
        """Per triplet (i, j, k), per link type, the RMS link residual at ``values``, pixels per
        coordinate: composition (view k, H_ik x against H_jk H_ij x), transfer (view k, whitened
        for the noise of the three observations, so about sigma for consistent tracks) and pose
        (the angles times the link's pixels per radian, link_sigma / its sigma)."""
        sums: dict = {}
        kinds = ["homography"] * len(self.composition) + ["transfer"] * len(self.transfer) + ["pose"] * len(self.pose)
        scale = [1.0] * (len(self.composition) + len(self.transfer)) + [self.link_sigma / s for *_, s in self.pose]
        order = self.triplets["homography"] + self.triplets["transfer"] + self.triplets["pose"]
        for f, kind, t, c in zip(self.link_factors(), kinds, order, scale):
            r = c * np.asarray(f.unwhitenedError(values))
            a = sums.setdefault(t, {}).setdefault(kind, [0.0, 0])
            a[0] += float(r @ r)
            a[1] += len(r)
        return {t: {kind: float(np.sqrt(ss / n)) for kind, (ss, n) in d.items()} for t, d in sums.items()}

    def pixel_model(self, p: int) -> lnk.PixelModel:
        pr = self.problems[p]
        return lnk.PixelModel(pr.model, pr.frame.T1, pr.frame.T2)

    def link_factors(self) -> list:
        out = []
        pms = {}

        def pm(p):
            if p not in pms:
                pms[p] = self.pixel_model(p)
            return pms[p]

        for p_ij, k_ij, p_jk, k_jk, p_ik, k_ik, x in self.composition:
            out.append(lnk.homography_composition_factor(pm(p_ij), k_ij, pm(p_jk), k_jk, pm(p_ik), k_ik, x,
                                                         self.link_sigma))
        for p_ik, p_jk, xi, xj, xk, W in self.transfer:
            out.append(lnk.epipolar_transfer_factor(pm(p_ik), pm(p_jk), xi, xj, xk, self.sigma, W))
        for p_ij, p_jk, p_ik, s in self.pose:  # the calibrated models' keys: R holds R, e holds t
            keys = [self.problems[p].model.keys for p in (p_ij, p_jk, p_ik)]
            out.append(lnk.pose_composition_factor(tuple(k.R for k in keys), tuple(k.e for k in keys), s, s))
        return out

    def graph(self, with_links: bool = True, with_priors: bool = True) -> gtsam.NonlinearFactorGraph:
        g = gtsam.NonlinearFactorGraph()
        for pr in self.problems:
            for f in pr.data_factors() + pr.gauge_factors():
                g.add(f)
            if with_priors:
                for f in pr.prior_factors():
                    g.add(f)
        if with_links:
            for f in self.link_factors():
                g.add(f)
        return g

    def marginals(self) -> gtsam.Marginals:
        """``gtsam.Marginals`` of the whole graph at ``params``, computed at the first call and kept
        (every pair's covariance query needs the whole graph's; it is not pickled)."""
        cached = self.__dict__.get("_marginals")
        if cached is None or cached[0] is not self.params:  # recomputed if the solution is replaced
            cached = (self.params, gtsam.Marginals(self.graph(), self.values()))
            self.__dict__["_marginals"] = cached
        return cached[1]

    def __getstate__(self):
        state = dict(self.__dict__)
        state.pop("_marginals", None)
        return state

    def values(self, params=None) -> gtsam.Values:
        v = gtsam.Values()
        for pr, p in zip(self.problems, params or self.params):
            v.insert(pr.values(p))
        return v


@dataclass
class ViewGraphResult:
    """Result of :meth:`ViewGraph.optimize`.

    pairs: dict (i, j) -> :class:`TwoViewResult` (same fields and covariance queries as
    :func:`fhgraph.estimate`'s; covariances come from the whole linked graph). status, iterations,
    cost_history (whole objective, pixels squared), initial_cost / final_cost (sum over pairs of
    cost (16), pixels squared, unweighted), link_cost (the links' part of the objective at the
    estimate), links: counts per link type, skipped: triplets left out, with the reason.
    link_rms: dict triplet (i, j, k) -> {link type: RMS link residual at the estimate, pixels per
    coordinate} (see :meth:`LinkedGraph.link_rms`); flagged: the triplets whose RMS exceeds 3 times
    its noise (``link_sigma`` for composition, ``sigma`` for transfer), sorted: links that the data
    contradict, such as tracks that join different 3D points or wrong plane labels, where the pairs'
    estimates are pulled apart (measured: F errors of 42 and 28 px with nothing else to show it).
    """

    pairs: dict
    status: Status
    iterations: int
    initial_cost: float
    final_cost: float
    link_cost: float
    cost_history: list
    links: dict
    skipped: list
    link_rms: dict = field(default_factory=dict)
    flagged: list = field(default_factory=list)


class ViewGraph:
    """Several view pairs, optionally linked, solved as one GTSAM graph.

    Args:
        sigma: noise of the image points, pixels.
        parameterization: "reduced" or "full", for every pair.
        relief: the relief of each pair's planes, as for :func:`fhgraph.estimate` (0.0: flat, the
            paper's model; a number of pixels; "estimate": each pair's planes from their points).
            Each pair keeps the whitening of its own estimate in the linked graph.
        K: known intrinsics: one (3, 3) matrix for every view, or a dict view -> (3, 3). Each pair is
            then the calibrated model (:func:`fhgraph.estimate` with K1, K2: R, t, n_k; its results
            have ``R``, ``t``, ``n``, ``E``), and ``optimize(links=[..., "pose"])`` can chain the
            relative poses around triplets (:func:`fhgraph.graph.links.pose_composition_factor`).
    """

    def __init__(self, *, sigma=1.0, parameterization: str = "reduced", relief=0.0, K=None):
        self.sigma = chk.check_sigma(sigma)
        self.parameterization = chk.check_choice(parameterization, "parameterization", ("reduced", "full"))
        if isinstance(relief, dict):
            raise ValueError("relief: a ViewGraph takes a number of pixels or 'estimate' (plane ids differ between "
                             "pairs)")
        self.relief = relief
        if isinstance(K, dict):
            self.K = {int(v): chk.check_intrinsics(k, f"K[{v!r}]") for v, k in K.items()}
        else:
            self.K = None if K is None else chk.check_intrinsics(K, "K")
        self._pairs: dict = {}

    def intrinsics(self, view: int):
        """The (3, 3) intrinsics of ``view``, or None for an uncalibrated graph."""
        if isinstance(self.K, dict):
            return self.K[view]
        return self.K

    @property
    def pairs(self) -> list:
        """The (i, j) pairs added, in insertion order."""
        return list(self._pairs)

    def add_pair(self, i: int, j: int, x_i, x_j, labels, *, tracks=None, priors=None) -> None:
        """Add the matches of views i and j.

        Args:
            i, j: view indices (integers >= 0, i != j; stored as i < j, the points swapped if needed).
            x_i, x_j: (N, 2) pixel coordinates in views i and j.
            labels: (N,) global plane ids shared by all pairs (-1 = on no plane).
            tracks: optional (N,) global track (3D point) ids, needed for epipolar transfer links
                and for ``weighting`` other than "none".
            priors: optional priors of this pair, as for :func:`fhgraph.estimate`.
        """
        for name, v in (("i", i), ("j", j)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise ValueError(f"{name}: expected a view index >= 0, got {v!r}")
        if i == j:
            raise ValueError(f"i, j: expected two different views, got {i} and {j}")
        x_i, x_j = chk.check_pair(x_i, x_j)
        chk.check_noise_scale(x_i, x_j, self.sigma, what=" (the graph's sigma)", points="x_i, x_j")
        labels = chk.check_labels(labels, len(x_i))
        if np.any(labels == -2):
            raise ValueError("labels: -2 (outlier) is not accepted by add_pair; drop those matches first")
        if tracks is not None:
            tracks = np.asarray(tracks)
            if tracks.shape != (len(x_i),):
                raise ValueError(f"tracks: expected ({len(x_i)},) integer track ids, got shape {tracks.shape}")
            if not np.issubdtype(tracks.dtype, np.integer):
                raise ValueError(f"tracks: expected ({len(x_i)},) integer track ids, got dtype {tracks.dtype}")
            if len(np.unique(tracks)) != len(tracks):
                raise ValueError("tracks: expected distinct track ids within a pair")
        if priors is not None and not isinstance(priors, (list, tuple)):
            raise TypeError(f"priors: expected a list of fhgraph prior objects, got {type(priors).__name__}")
        priors = list(priors or [])
        for p in priors:
            if not hasattr(p, "factors"):
                raise TypeError(f"priors: expected fhgraph prior objects, got {type(p).__name__}")
        if i > j:
            # stored as (j, i) with the points swapped: each prior is re-expressed for the exchanged
            # views (view 2's epipole becomes view 1's, a homography its inverse; fhgraph.priors)
            bad = [type(p).__name__ for p in priors if not hasattr(p, "swapped")]
            if bad:
                raise TypeError(f"priors: the pair ({i}, {j}) is stored as ({j}, {i}) with its views exchanged, and "
                                f"{bad[0]} cannot say what it means for exchanged views (it has no swapped()); "
                                f"add the pair as ({j}, {i}) with the points and the prior in that order")
            priors = [p.swapped() for p in priors]
            i, j, x_i, x_j = j, i, x_j, x_i
        if (int(i), int(j)) in self._pairs:
            raise ValueError(f"i, j: the pair ({i}, {j}) is already in the graph")
        if isinstance(self.K, dict):
            missing = [v for v in (int(i), int(j)) if v not in self.K]
            if missing:
                raise ValueError(f"i, j: no intrinsics for view(s) {missing} in the graph's K (views {sorted(self.K)})")
        self._pairs[(int(i), int(j))] = _Pair(int(i), int(j), x_i, x_j, labels, tracks, priors)

    # ----------------------------------------------------------------------------------------
    def _weights(self, pairs: list, weighting: str) -> dict:
        """Per pair, per point residual weight sqrt(1 / m) ("split") or sqrt(2 / (m + 1)) ("track"), m
        the mean over the two views of the number of pairs using the observation."""
        count = {}
        for P in pairs:
            if P.tracks is None:
                raise ValueError(f"weighting: {weighting!r} needs tracks for every pair; pair ({P.i}, {P.j}) has none")
            for t in P.tracks:
                for v in (P.i, P.j):
                    count[(v, int(t))] = count.get((v, int(t)), 0) + 1
        out = {}
        for P in pairs:
            m = np.array([(count[(P.i, int(t))] + count[(P.j, int(t))]) / 2 for t in P.tracks])
            out[(P.i, P.j)] = np.sqrt(1.0 / m if weighting == "split" else 2.0 / (m + 1.0))
        return out

    def optimize(self, link=None, *, links=("homography",), link_sigma=None,
                 weighting: str = "none", min_transfer_angle: float = 5.0, options=None) -> ViewGraphResult:
        """Estimate every pair (jointly, as :func:`fhgraph.estimate`), then solve the whole graph.

        Args:
            link: the old switch for ``links=()`` (kept for compatibility, with a DeprecationWarning):
                False is ``links=()``, True the given ``links``.
            links: which link types: "homography" (composition, the default), "transfer"
                (epipolar) and, with K, "pose" (R_ik = R_jk R_ij and t_ik in the plane of R_jk t_ij
                and t_jk, noise ``link_sigma`` / f radians, f the mean focal length of the three
                views: an angle that moves a point by about link_sigma px); ``()`` for none: the
                pairs are then independent and get the same estimates as per-pair
                :func:`fhgraph.estimate`. On the Corridor, homography links alone lowered the mean
                Zhang distance to the calibrated F from 4.22 to 3.39 px, transfer links alone raised it to 4.73
                (106 of 165 triplets skipped as collinear), both gave 3.88; on synthetic arcs transfer
                links also made F slightly worse, and they slow convergence.
            link_sigma: sigma of the composition links, pixels (default: the graph's sigma).
            weighting: "none", "split" or "track" (see the module docstring; "track" gives honest
                covariances in our measurements).
            min_transfer_angle: degrees; triplets whose camera centres look more collinear are not
                given transfer links.
            options: :class:`SolverOptions` or a dict.
        """
        if not self._pairs:
            raise ValueError("ViewGraph: no pairs; add_pair first")
        if link is not None:
            import warnings

            if not isinstance(link, (bool, np.bool_)):
                raise TypeError(f"link: expected True or False, got {type(link).__name__}")
            warnings.warn("ViewGraph.optimize(link=...) is deprecated: pass links=() for independent pairs",
                          DeprecationWarning, stacklevel=2)
            if not link:
                links = ()
        if isinstance(links, str):  # one link type
            links = (links,)
        try:
            links = tuple(links)
        except TypeError:
            raise TypeError(f"links: expected 'homography', 'transfer' or a list of them, got "
                            f"{type(links).__name__}") from None
        bad = [k for k in links if k not in ("homography", "transfer", "pose")]
        if bad:
            raise ValueError(f"links: expected 'homography', 'transfer' and/or 'pose', got {bad}")
        if "pose" in links and self.K is None:
            raise ValueError("links: 'pose' needs known intrinsics (ViewGraph(K=...)): an uncalibrated pair has no "
                             "relative pose")
        a = min_transfer_angle
        if isinstance(a, bool) or not isinstance(a, (int, float, np.integer, np.floating)) or not 0 <= a < 180:
            raise ValueError(f"min_transfer_angle: expected a number of degrees in [0, 180), got {chk.plain(a)!r}")
        weighting = chk.check_choice(weighting, "weighting", ("none", "split", "track"))
        link_sigma = self.sigma if link_sigma is None else chk.check_sigma(link_sigma, "link_sigma")
        opts = as_options(options)
        pairs = list(self._pairs.values())
        index = {(P.i, P.j): p for p, P in enumerate(pairs)}
        weights = self._weights(pairs, weighting) if weighting != "none" else {}
        problems, params, singles = [], [], []
        for p, P in enumerate(pairs):
            try:
                r = estimate_labelled(P.x1, P.x2, P.labels, method="joint", sigma=self.sigma,
                                      parameterization=self.parameterization, options=opts, priors=P.priors,
                                      relief=self.relief, K1=self.intrinsics(P.i), K2=self.intrinsics(P.j))
                if r.R is not None and r.t is None:
                    raise DegenerateError(f"pair ({P.i}, {P.j}): a pure rotation ({r.status}); a linked graph needs "
                                          "a translation in every pair")
            except ValueError as exc:
                raise type(exc)(f"pair ({P.i}, {P.j}): {exc}") from exc
            pr = r._state.problem.on_pair(p)
            if weighting != "none":
                w = weights[(P.i, P.j)]
                groups = {"off": w[P.labels < 0]}
                for k, pid in enumerate(pr.plane_ids):
                    groups[k] = w[P.labels == pid]
                pr = pr.replace(noise=pr.noise.reweighted(groups))
            problems.append(pr)
            params.append(r._state.params)
            singles.append(r)
        lg = LinkedGraph(problems=problems, params=params, link_sigma=link_sigma, sigma=self.sigma)
        skipped = []
        if links:
            self._add_links(lg, pairs, index, singles, links, min_transfer_angle, skipped)
        graph = lg.graph()
        initial = lg.values()
        if not lg.composition and not lg.transfer and not lg.pose and weighting == "none":
            # nothing couples the pairs and nothing reweights them: each pair is already at its optimum
            ok = all(r.status == Status.CONVERGED for r in singles)
            out = SolveOutput(values=initial, iterations=0, status=Status.CONVERGED if ok else Status.MAX_ITERATIONS,
                              history=[graph.error(initial)])
        else:
            out = solve(graph, initial, opts, driver="python")  # linear in the graph size (see _solve)
        final = [pr.read(out.values) for pr in problems]
        lg.params = final
        data_graph = lg.graph(with_links=False)
        link_cost = 2.0 * (graph.error(out.values) - data_graph.error(out.values)) * self.sigma**2
        results, c0, c1 = {}, 0.0, 0.0
        for p, (P, pr) in enumerate(zip(pairs, problems)):
            res = self._pair_result(P, pr, params[p], final[p], lg, out, singles[p].relief)
            results[(P.i, P.j)] = res
            c0 += res.initial_cost
            c1 += res.final_cost
        link_rms = lg.link_rms(out.values)
        limit = {"homography": 3.0 * link_sigma, "transfer": 3.0 * self.sigma, "pose": 3.0 * link_sigma}
        flagged = sorted(t for t, d in link_rms.items() if any(v > limit[kind] for kind, v in d.items()))
        return ViewGraphResult(pairs=results, status=out.status, iterations=out.iterations, initial_cost=c0,
                               final_cost=c1, link_cost=float(link_cost),
                               cost_history=[2.0 * c * self.sigma**2 for c in out.history],
                               links={"homography": len(lg.composition), "transfer": len(lg.transfer),
                                      "pose": len(lg.pose)},
                               skipped=skipped, link_rms=link_rms, flagged=flagged)

    def _add_links(self, lg, pairs, index, singles, links, min_angle, skipped):
        succ: dict = {}  # view -> the later views it is paired with
        for i, j in index:
            succ.setdefault(i, set()).add(j)
        # the triplets i < j < k whose three pairs are all in the graph, in the order of (i, j, k)
        triplets = [(i, j, k) for i in sorted(succ) for j in sorted(succ[i]) if j > i
                    for k in sorted(succ[i] & succ.get(j, set())) if k > j]
        for i, j, k in triplets:
            p_ij, p_jk, p_ik = index[(i, j)], index[(j, k)], index[(i, k)]
            if "homography" in links:
                pij, pjk, pik = (lg.problems[p] for p in (p_ij, p_jk, p_ik))
                for q in sorted(set(pij.plane_ids) & set(pjk.plane_ids) & set(pik.plane_ids)):
                    P = pairs[p_ik]
                    x = P.x1[P.labels == q]
                    if len(x) < 4:
                        P = pairs[p_ij]
                        x = P.x1[P.labels == q]
                    lg.composition.append((p_ij, pij.plane_ids.index(q), p_jk, pjk.plane_ids.index(q),
                                           p_ik, pik.plane_ids.index(q), x))
                    lg.triplets["homography"].append((i, j, k))
            if "pose" in links:
                f = float(np.mean([np.mean(np.diag(self.intrinsics(v))[:2]) for v in (i, j, k)]))
                lg.pose.append((p_ij, p_jk, p_ik, lg.link_sigma / f))
                lg.triplets["pose"].append((i, j, k))
            if "transfer" in links:
                Pik, Pjk = pairs[p_ik], pairs[p_jk]
                if Pik.tracks is None or Pjk.tracks is None:
                    skipped.append(((i, j, k), "transfer: no tracks"))
                    continue
                angle = _epipole_angle(singles[p_ik].e2, singles[p_jk].e2, Pik.x2)
                if angle < min_angle:
                    skipped.append(((i, j, k), f"transfer: camera centres nearly collinear (epipoles "
                                               f"{angle:.2f} deg apart in view {k})"))
                    continue
                common, a_idx, b_idx = np.intersect1d(Pik.tracks, Pjk.tracks, return_indices=True)
                if len(common) == 0:
                    continue
                xi, xj, xk = Pik.x1[a_idx], Pjk.x1[b_idx], Pik.x2[a_idx]
                W = lnk.transfer_whitening(singles[p_ik].F, singles[p_jk].F, xi, xj)
                lg.transfer.append((p_ik, p_jk, xi, xj, xk, W))
                lg.triplets["transfer"].append((i, j, k))

    def _pair_result(self, P, pr, params0, params, lg, out, relief) -> TwoViewResult:
        frame = pr.frame

        def to_pixels(p):
            Fn, Hn = pr.FH(p)
            return frame.F_to_pixels(Fn), [frame.H_to_pixels(H) for H in Hn]

        F0, H0 = to_pixels(params0)
        F, Hs = to_pixels(params)
        _, c0 = cost_terms(F0, H0, pr.plane_ids, P.x1, P.x2, P.labels)
        res, c1 = cost_terms(F, Hs, pr.plane_ids, P.x1, P.x2, P.labels)
        e2 = frame.e2_to_pixels(pr.model.epipole(params))  # F^T e2 = 0 exactly
        prior_cost = 2.0 * sum(f.error(out.values) for f in pr.prior_factors()) * self.sigma**2
        calibrated = getattr(pr.model, "calibrated", False)
        result = TwoViewResult(F=F, H=dict(zip(pr.plane_ids, Hs)), e2=e2, prior_cost=float(prior_cost),
                               labels=P.labels, inliers=np.ones(len(P.x1), bool), residuals=res, status=out.status,
                               iterations=out.iterations, initial_cost=c0, final_cost=c1,
                               cost_history=[2.0 * c * self.sigma**2 for c in out.history], method="joint",
                               parameterization="calibrated" if calibrated else self.parameterization,
                               sigma=self.sigma, relief=dict(relief), _state=Solution(pr, params, linked=lg))
        return with_pose(result, params, pr.plane_ids) if calibrated else result


def _epipole_angle(e_a: np.ndarray, e_b: np.ndarray, x: np.ndarray) -> float:
    """Angle in degrees between two epipoles (homogeneous, pixels) of one view, seen from a pinhole
    at the centroid of the view's points x with a focal length equal to their extent."""
    c = x.mean(axis=0)
    f = max(float(np.ptp(x, axis=0).max()), 1.0)
    K = np.array([[f, 0, c[0]], [0, f, c[1]], [0, 0, 1.0]])
    ra, rb = np.linalg.solve(K, e_a), np.linalg.solve(K, e_b)
    cosang = abs(ra @ rb) / (np.linalg.norm(ra) * np.linalg.norm(rb))
    return float(np.degrees(np.arccos(min(1.0, cosang))))
