"""Multi-plane labelling by energy minimization (PEARL, Isack and Boykov, IJCV 2012).

The matches are labelled with one of K candidate homographies or with "no plane" by minimizing

    E(L) = sum_i D_i(L_i) + sum_(i,j) w_ij [L_i != L_j] + beta * (number of planes used)

* data: D_i(k) = S_H,k(i) / sigma^2 for a plane (the Sampson error (15) in units of the noise) when
  that passes the plane's inlier test (below chi2_2(level)), else a cap (5 chi2_2(level)); the
  constant D_i(none) = chi2_2(level) for "no plane"; the cap for every plane at a match that failed
  the epipolar test (it stays off every plane);
* smoothness (Potts): neighbours in the 4-dimensional space of matches (x1, x2) prefer one label;
  w_ij = lambda exp(-d_ij^2 / rho^2), d_ij their distance, rho the median distance of a match to its
  k-th neighbour. Wrong matches are far from every other match in that space (their x2 is unrelated
  to their x1), so they hardly couple;
* label cost: each plane used costs beta, so a plane must explain enough matches to exist.

The minimization alternates alpha-expansion moves (Boykov, Veksler and Zabih 2001; each move is a
minimum cut, computed by PyMaxflow's Boykov-Kolmogorov max-flow, see :func:`alpha_expansion`), a greedy removal of planes whose
label cost is not paid back, and a refit of every used plane's homography to its matches; it stops
when the energy no longer decreases. The candidates are the planes of the sequential search plus
homographies compatible with F through 3 matches drawn from small neighbourhoods (nearby matches
tend to lie on one plane), so planes that the sequential search merged can be separated.

:func:`energy_labels` is step 4 of :func:`fhgraph.detection.detect_planes` (from the planes of the
sequential search, with local candidates and refits); :func:`energy_assignment` relabels matches for
fixed F and homographies (``fhgraph.estimate(labels=None)`` after the joint refinement).
"""

from __future__ import annotations

import math

import numpy as np

from .. import _checks as chk
from ..geometry import sampson_F, sampson_H
from ..options import as_options
from .compatible import compatible_batch, compatible_fit, dlt4_batch
from .neighbours import nearest_neighbours
from .options import PlaneDetectionOptions
from .support import hypothesis_errors, spread
from .thresholds import inlier_thresholds

__all__ = ["neighbour_graph", "alpha_expansion", "energy", "disagreement", "expansion_gain_bound", "minimize", "energy_labels", "energy_assignment"]


_MAX_CAPACITY = 2**30  # the capacities are C ints (both backends); the total flow must fit too


#: the last graph built by :func:`neighbour_graph`: (its arguments, its edges)
_LAST_GRAPH: tuple = ((), ())


def neighbour_graph(Z: np.ndarray, k: int, smoothness: float):
    """Edges (i, j, w) of the symmetric k-nearest-neighbour graph of the rows of Z (n, d), i < j."""
    global _LAST_GRAPH
    Z = np.asarray(Z)
    # fhgraph.estimate(labels=None) asks twice for the graph of the same matches (the plane search
    # and the re-assignment): the last one is kept (copies handed out, so callers cannot alter it)
    key = (Z.dtype.str, Z.shape, Z.tobytes(), k, smoothness)
    last = _LAST_GRAPH
    if last[0] != key:
        last = _LAST_GRAPH = (key, _neighbour_graph(Z, k, smoothness))
    return tuple(a.copy() for a in last[1])


def _neighbour_graph(Z, k, smoothness):
    n = len(Z)
    k = min(int(k), n - 1)
    if k < 1 or smoothness == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    dist, nb = nearest_neighbours(Z, k)
    rho = float(np.median(dist[:, -1]))
    i = np.repeat(np.arange(n), k)
    j = nb.ravel()
    a, b = np.minimum(i, j), np.maximum(i, j)
    key = np.unique(a * n + b)
    a, b = key // n, key % n
    d2 = np.sum((Z[a] - Z[b]) ** 2, axis=1)
    w = smoothness * np.exp(-d2 / rho**2) if rho > 0 else np.full(len(a), float(smoothness))
    return a, b, w


def energy(labels, D, ei, ej, w, label_cost: float, free: int) -> float:
    """E(L) above; ``free`` is the label ("no plane") that costs no label cost."""
    return _Labelling(labels, D, ei, ej).energy(w, label_cost, free)


class _Labelling:
    """What the energy, the moves and their bounds read of one labelling, computed once: the data
    cost each match takes, the labels at both ends of every edge and which edges disagree
    (:func:`minimize` evaluates several moves, bounds and energies per labelling); D None: no data
    costs (for :func:`disagreement` alone)."""

    def __init__(self, labels, D, ei, ej):
        self.labels = labels
        self.Dl = None if D is None else D[labels, np.arange(D.shape[1])]
        self.lp, self.lq = labels[ei], labels[ej]
        self.diff = self.lp != self.lq
        self._V00 = self._used = None

    def energy(self, w, label_cost: float, free: int) -> float:
        data = float(self.Dl.sum())
        smooth = float(np.sum(w[self.diff]))
        used = np.bincount(self.labels, minlength=max(free + 1, 1)) > 0
        if 0 <= free < len(used):
            used[free] = False
        return data + smooth + label_cost * int(used.sum())

    def disagreement(self, ei, ej, w) -> np.ndarray:
        n, d = len(self.labels), self.diff
        return np.bincount(ei[d], w[d], n) + np.bincount(ej[d], w[d], n)

    def V00(self, w):
        if self._V00 is None:
            self._V00 = w * self.diff
        return self._V00

    def used(self):
        """(m, the (m,) mask of the labels in use), m = the largest label + 1."""
        if self._used is None:
            m = int(self.labels.max()) + 1
            self._used = m, np.bincount(self.labels, minlength=m) > 0
        return self._used


def _move_graph(labels, alpha: int, D, ei, ej, w, state=None):
    """The s-t graph of one alpha-expansion move: integer t-link and pair capacities (Kolmogorov and
    Zabih 2004), scaled from the energies (at most 1e4 units per unit of energy, total below 2^30).
    ``state``: the :class:`_Labelling` of ``labels`` with D, if known."""
    n = len(labels)
    st = _Labelling(labels, D, ei, ej) if state is None else state
    lp, lq = st.lp, st.lq
    V00 = st.V00(w)
    V01 = w * (lp != alpha)
    V10 = w * (lq != alpha)
    # E = const + sum_i a_i x_i + sum_(i,j) (V01 + V10 - V00) (1 - x_i) x_j, with V11 = 0
    a = D[alpha] - st.Dl + np.bincount(ei, V10 - V00, n) - np.bincount(ej, V10, n)
    pair = V01 + V10 - V00
    total = float(np.abs(a).sum() + pair.sum())
    scale = min(1e4, _MAX_CAPACITY / total) if total > 0 else 1.0
    return np.round(a * scale).astype(np.int64), np.round(pair * scale).astype(np.int64)


#: the max-flow backend of the moves of :func:`minimize` (see :func:`alpha_expansion`)
MOVE_BACKEND = "bk"


def alpha_expansion(labels, alpha: int, D, ei, ej, w, backend: str = "bk") -> np.ndarray:
    """The labelling within one alpha-expansion of ``labels`` of least data + smoothness energy.

    Binary variable x_i = 1: i takes alpha, 0: it keeps its label. For Potts terms the move energy is
    submodular and is minimized exactly by a minimum s-t cut (Kolmogorov and Zabih 2004): node i on
    the source side <=> x_i = 0. Both backends cut the same integer-capacity graph and return the
    nodes not reachable from the source in the residual graph (the smallest source side), so they
    give the same labels: "bk", PyMaxflow's Boykov-Kolmogorov max-flow (``maxflow``, made for these
    graphs), or "scipy", ``scipy.sparse.csgraph.maximum_flow`` (Dinic; the reference, 5-6x slower;
    scipy is not a dependency of fhgraph: install it for this backend).
    """
    return _expand(labels, alpha, D, ei, ej, w, backend)


def _expand(labels, alpha: int, D, ei, ej, w, backend: str, state=None) -> np.ndarray:
    """:func:`alpha_expansion`, with the :class:`_Labelling` ``state`` of ``labels`` if known."""
    n = len(labels)
    a, pair = _move_graph(labels, alpha, D, ei, ej, w, state)
    if backend == "bk":
        import maxflow

        # the graph reversed (edges flipped, source and sink swapped): its source side is the
        # original's sink side, and BK puts the nodes of neither search tree (those that neither
        # the source reaches nor reach the sink) on the source side, as the smallest source side does
        g = maxflow.Graph[int](n, len(ei))
        nodes = g.add_nodes(n)
        g.add_grid_tedges(nodes, np.maximum(-a, 0), np.maximum(a, 0))
        if len(ei):
            g.add_edges(ei, ej, np.zeros_like(pair), pair)
        g.maxflow()
        take = ~g.get_grid_segments(nodes)  # source side of the reversed graph
    elif backend == "scipy":
        take = _sink_side_scipy(a, pair, ei, ej, n)
    else:
        raise ValueError(f"backend: expected 'bk' or 'scipy', got {backend!r}")
    out = labels.copy()
    out[take] = alpha
    return out


def _sink_side_scipy(a, pair, ei, ej, n):
    """The sink side (n,) bool of the minimum cut by scipy's maximum_flow (see :func:`alpha_expansion`)."""
    try:
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import breadth_first_order, maximum_flow
    except ImportError as exc:
        raise ImportError("backend='scipy' (the reference max-flow) needs scipy, which fhgraph does not install "
                          "(pip install scipy, or fhgraph's [test] extra); the default backend 'bk' does not") from exc

    idx = np.arange(n)
    s, t = n, n + 1
    pos = a > 0
    rows = np.concatenate([np.full(int(pos.sum()), s), idx[~pos], ei])
    cols = np.concatenate([idx[pos], np.full(int((~pos).sum()), t), ej])
    cap = np.concatenate([a[pos], -a[~pos], pair])
    keep = cap > 0
    G = csr_matrix((cap[keep].astype(np.int32), (rows[keep], cols[keep])), shape=(n + 2, n + 2))
    G.sum_duplicates()
    flow = maximum_flow(G, s, t, method="dinic").flow
    residual = (G - flow).tocsr()
    residual.data[residual.data < 0] = 0
    residual.eliminate_zeros()
    source_side = breadth_first_order(residual, s, directed=True, return_predecessors=False)
    take = np.ones(n + 2, bool)
    take[source_side] = False
    return take[:n]


def disagreement(labels, ei, ej, w) -> np.ndarray:
    """(n,) the summed weights of the edges at each match whose ends have different labels."""
    return _Labelling(labels, None, ei, ej).disagreement(ei, ej, w)


def expansion_gain_bound(labels, alpha: int, D, ei, ej, w, label_cost: float, free: int, s=None) -> float:
    """An upper bound on the energy decrease E(L) - E(L') over all alpha-expansions L' of L, minus the
    label cost that a new alpha adds (so a bound <= 0: no expansion of alpha lowers the energy).

    A match i that takes alpha saves at most d_i = D_i(L_i) - D_i(alpha) + (the weights of its edges
    whose labels differ now; an edge saves at most its weight, and only if an end changes). A plane k
    (other than alpha and "no plane") whose label cost is saved must hand every match to alpha, so it
    saves at most max(sum_k max(d_i, 0), sum_k d_i + beta). Lets :func:`minimize` skip the moves that
    it would reject, without changing its result. ``s``: :func:`disagreement` of ``labels``, if known.
    """
    return _gain_bound(_Labelling(labels, D, ei, ej), alpha, D, ei, ej, w, label_cost, free, s)


def _gain_bound(state, alpha: int, D, ei, ej, w, label_cost: float, free: int, s=None) -> float:
    """:func:`expansion_gain_bound` of the labelling whose :class:`_Labelling` is ``state``."""
    labels = state.labels
    if s is None:
        s = state.disagreement(ei, ej, w)
    d = state.Dl - D[alpha] + s
    d[labels == alpha] = 0.0
    m, used = state.used()
    P = np.bincount(labels, np.maximum(d, 0.0), m)
    S = np.bincount(labels, d, m)
    gain = P.copy()
    costly = used.copy()
    costly[[k for k in (alpha, free) if k < m]] = False
    gain[costly] = np.maximum(P[costly], S[costly] + label_cost)
    new_cost = label_cost if (alpha != free and not (alpha < m and used[alpha])) else 0.0
    return float(gain.sum()) - new_cost


def minimize(data, fit, hypotheses: list, init: np.ndarray, ei, ej, w, label_cost: float, gen,
             max_rounds: int = 10):
    """PEARL: labels (n,) (-1 = no plane, else the index of a hypothesis) and the refitted hypotheses.

    ``data(Hs)`` gives the (len(Hs) + 1, n) data costs with the last row for "no plane";
    ``fit(mask)`` refits a homography to the matches of a mask (or None); ``init`` are starting labels.
    After the first sweep of expansions only the hypotheses in use (and "no plane") are expanded, as
    PEARL discards hypotheses without support (AdelaideRMF-H, 3 runs: the same mean error, 5.28%, in
    15% less time).
    """
    Hs = list(hypotheses)
    K = len(Hs)
    free = K
    D = data(Hs)
    labels = np.where(init < 0, free, init).astype(np.int64)
    # en is always the energy of (labels, D), and st their _Labelling: an unchanged labelling is
    # not evaluated again (same arrays, same sums, the same decisions)
    st = _Labelling(labels, D, ei, ej)
    en = st.energy(w, label_cost, free)
    active = np.arange(K + 1)
    for rnd in range(max_rounds):
        start = en
        s = st.disagreement(ei, ej, w)
        if rnd > 0:  # PEARL: hypotheses left without support after a sweep are discarded
            active = np.union1d(np.unique(labels), [free])
        for alpha in gen.permutation(active):
            tol = 1e-9 * max(abs(en), 1.0)
            if _gain_bound(st, int(alpha), D, ei, ej, w, label_cost, free, s) <= 0.5 * tol:
                continue  # no expansion of alpha can lower the energy: the move would be rejected
            new = _expand(labels, int(alpha), D, ei, ej, w, MOVE_BACKEND, st)
            if np.array_equal(new, labels):
                continue  # its energy is en: rejected
            st_new = _Labelling(new, D, ei, ej)
            e_new = st_new.energy(w, label_cost, free)
            if e_new < en - tol:  # label costs: an expansion must pay for a new plane
                labels, en, st = new, e_new, st_new
                s = st.disagreement(ei, ej, w)
        for k in np.unique(labels):  # drop planes whose label cost is not paid back
            if k == free:
                continue
            m = labels == k
            Dk = D[:, m].copy()
            Dk[k] = np.inf
            new = labels.copy()
            new[m] = np.argmin(Dk, axis=0)
            st_new = _Labelling(new, D, ei, ej)
            e_new = st_new.energy(w, label_cost, free)
            if e_new < en:
                labels, en, st = new, e_new, st_new
        refits = list(Hs)
        for k in np.unique(labels):
            if k != free:
                H = fit(labels == k)
                if H is not None:
                    refits[k] = H
        if any(H is not H_old for H, H_old in zip(refits, Hs)):  # else D_new = D: the same energy
            D_new = data(refits)
            st_new = _Labelling(labels, D_new, ei, ej)
            e_new = st_new.energy(w, label_cost, free)
            if e_new < en:  # least-squares refits need not lower the truncated costs: kept only when they do
                Hs, D, en, st = refits, D_new, e_new, st_new
        if en >= start - 1e-9 * max(abs(start), 1.0):
            break
    return np.where(labels == free, -1, labels), Hs



def _energy_data(S: np.ndarray, F_ok: np.ndarray, chi2_2: float) -> np.ndarray:
    """Data costs (K + 1, n) of the energy labelling from S_H / sigma^2 (K, n): a plane only for the
    matches that pass its inlier test and the epipolar test (else 5 chi2_2), chi2_2 for "no plane"."""
    D = np.where((S >= chi2_2) | ~F_ok, 5.0 * chi2_2, S)
    return np.vstack([D, np.full((1, S.shape[1]), chi2_2)])


#: most local candidates kept for the energy labelling (the best by inlier count, distinct inlier sets)
_MAX_LOCAL = 30


def _local_hypotheses(X1, x2n, F_ok, A, e2, Z, gen, m: int, k: int) -> np.ndarray:
    """Up to m homographies (K, 3, 3): each through a random epipolar inlier and 2 of its k nearest
    epipolar inliers in (x1, x2), compatible with F when A, e2 are given (else 4-point DLT)."""
    idx = np.flatnonzero(F_ok)
    s = 3 if A is not None else 4
    k = min(k, len(idx) - 1)
    if m == 0 or k < s - 1:
        return np.zeros((0, 3, 3))
    _, nb = nearest_neighbours(Z[idx], k)
    nb = np.column_stack([np.arange(len(idx)), nb])  # column 0: the seed itself
    seeds = gen.integers(0, len(idx), m)
    pick = np.argsort(gen.random((m, k)), axis=1)[:, :s - 1] + 1  # column 0 is the seed itself
    samples = idx[np.column_stack([seeds, nb[seeds[:, None], pick]])]
    X2 = np.column_stack([x2n, np.ones(len(x2n))])
    H, ok = compatible_batch(A, e2, X1[samples], X2[samples]) if A is not None else \
        dlt4_batch(X1[samples], X2[samples])
    return H[ok]


def energy_labels(found, X1, x2n, Z, F_ok, sigma_n, chi2_2, A, e2, fit, min_points, width, max_planes,
                   opts, gen, search, t_taken=None):
    """Step 4 of :func:`fhgraph.detection.detect_planes` by energy minimization, from the labels ``found``.

    All in the normalized frame of the caller. ``search(idx)`` gives the
    :class:`fhgraph.detection.ransac.PlaneSearch` of a pool of matches, for the a-contrario test
    (``log10_nfa``) that every plane of the result must pass (as in the sequential search: a plane
    whose support could be a chance alignment of points off the planes is dissolved). The planes are
    tested largest first; each must also pass the sequential search's bound without the matches that
    a larger plane kept explains (Sampson error below ``t_taken`` under it, normalized frame; None:
    the search's own tolerance)."""
    t = chi2_2 * sigma_n**2
    Hs, init = [], np.full(len(X1), -1, dtype=np.int64)
    for k in range(int(found.max()) + 1):
        H = fit(found == k)
        if H is not None:
            init[found == k] = len(Hs)
            Hs.append(H)
    # local candidates: those with enough inliers and an inlier set unlike those of better ones, refitted
    loc = _local_hypotheses(X1, x2n, F_ok, A, e2, Z, gen, opts.local_samples, opts.neighbours)
    if len(loc):
        inl = (hypothesis_errors(loc, X1, x2n) < t) & F_ok
        count = inl.sum(axis=1)
        order = np.argsort(-count, kind="stable")
        order = order[count[order] >= min_points]
        B = inl[order].astype(np.float32)
        common = B @ B.T  # shared inliers of every pair of candidates
        union = count[order][:, None] + count[order][None, :] - common
        kept: list[int] = []
        for r in range(len(order)):
            if len(kept) >= _MAX_LOCAL:
                break
            if kept and np.any(common[r, kept] > 0.8 * union[r, kept]):
                continue  # nearly the inlier set of a better candidate (Jaccard index)
            kept.append(r)
            H = fit(inl[order[r]])
            if H is not None:
                Hs.append(H)
    if not Hs:
        return found

    errors: dict = {}  # id(H) -> (H, its Sampson errors): a refit keeps the unchanged planes' objects

    def data(H_list):
        new = [H for H in H_list if id(H) not in errors]
        if new:
            for H, e in zip(new, hypothesis_errors(np.stack(new), X1, x2n)):
                errors[id(H)] = (H, e)  # H kept referenced, so that its id is not reused
        return _energy_data(np.stack([errors[id(H)][1] for H in H_list]) / sigma_n**2, F_ok, chi2_2)

    ei, ej, w = neighbour_graph(Z, opts.neighbours, opts.smoothness)
    labels, Hs = minimize(data, fit, Hs, init, ei, ej, w, opts.label_cost, gen)
    # planes too small, lines of points, chance alignments and beyond max_planes (the smallest) join
    # no plane
    ids = [k for k in np.unique(labels[labels >= 0])
           if (labels == k).sum() >= min_points
           and min(spread(X1[labels == k, :2]), spread(x2n[labels == k])) > width]
    ids.sort(key=lambda k: -int((labels == k).sum()))
    if opts.max_nfa is not None:
        # the homographies here are fitted to the very matches tested, which favours them: the bound
        # is a hundred times stricter than that of the sequential search (measured on synthetic scenes
        # with points off the planes: chance planes of 12 such points otherwise pass)
        bound = math.log10(opts.max_nfa)  # the sequential search's
        limit = bound - 2.0
        kept = []
        taken = np.zeros(len(X1), bool)  # explained by a larger plane kept before (S_H < t_taken under it)
        for k in ids:
            idx = np.flatnonzero(F_ok & ((labels == k) | (labels < 0)))
            pool = search(idx)
            # tested with the homography compatible with F through the plane's matches (3 parameters;
            # a DLT refit, 8 parameters, fits a handful of points off the planes too well to tell)
            H = compatible_fit(A, e2, X1[labels == k], x2n[labels == k]) if A is not None else None
            H = Hs[k] if H is None else H
            inl = hypothesis_errors(H[None], pool.X1, pool.x2)[0] < pool.t
            ok = pool.log10_nfa(H, inl) <= limit
            if ok and taken.any():  # and, at the sequential search's bound, on what no larger plane explains
                own = ~taken[idx]
                inl_x = inl[own]
                ok = inl_x.sum() >= min_points and search(idx[own]).log10_nfa(H, inl_x) <= bound
            if ok:
                kept.append(k)
                # the kept planes' errors were computed for the energy's data costs (data() above)
                taken |= errors[id(Hs[k])][1] < (t if t_taken is None else t_taken)
            else:
                labels[labels == k] = -1
        ids = kept
    if max_planes is not None:
        ids = ids[:max_planes]
    out = np.full(len(X1), -1, dtype=np.int64)
    for n, k in enumerate(ids):
        out[labels == k] = n
    return out


def energy_assignment(x1, x2, F, H: dict, labels, *, sigma=1.0, level=0.99, options=None, rng=None,
                      graph=None, plane_sigma=None) -> np.ndarray:
    """Labels of all matches for given F and plane homographies, by the energy of this module.

    Used by ``fhgraph.estimate(labels=None)`` after the joint refinement: the homographies stay fixed
    (no refits, no new candidates); each match takes a plane, or no plane (-1), minimizing the Sampson
    data term, the smoothness between neighbouring matches and the cost per plane, from ``labels``.
    Matches that fail the epipolar test (S_F >= sigma^2 chi2_1(level)) get -1. Planes left with fewer
    than 4 matches get -1 too. Returns labels with the keys of ``H`` (and -1). ``graph``: the edges
    (i, j, w) of :func:`neighbour_graph` of the matches (x1, x2), when already built (they depend on
    the matches and the options only). ``plane_sigma``: optional dict plane id -> the tolerance
    sqrt(sigma^2 + tau_k^2) (pixels) of that plane's homography errors
    (:func:`fhgraph.detection.tolerance.plane_tolerances`); its data term is then S_H,k / sigma_k^2.
    """
    opts: PlaneDetectionOptions = as_options(options, PlaneDetectionOptions)
    gen = chk.as_rng(rng)
    t_F, t_H = inlier_thresholds(sigma, level)
    ids = sorted(H)
    F_ok = sampson_F(F, x1, x2) < t_F
    chi2_2 = t_H / sigma**2
    if not ids:
        return np.full(len(x1), -1, dtype=np.int64)
    sk = {k: sigma for k in ids} if plane_sigma is None else {k: plane_sigma.get(k, sigma) for k in ids}
    D = _energy_data(np.stack([sampson_H(H[k], x1, x2) / sk[k] ** 2 for k in ids]), F_ok, chi2_2)
    pos = {k: n for n, k in enumerate(ids)}
    init = np.array([pos.get(int(v), -1) for v in labels], dtype=np.int64)
    ei, ej, w = graph if graph is not None else neighbour_graph(np.column_stack([x1, x2]), opts.neighbours,
                                                                  opts.smoothness)
    lab, _ = minimize(lambda _: D, lambda m: None, [None] * len(ids), init, ei, ej, w, opts.label_cost,
                                 gen)
    out = np.where(lab < 0, -1, np.asarray(ids, dtype=np.int64)[np.maximum(lab, 0)])
    for k in ids:
        if 0 < (out == k).sum() < 4:
            out[out == k] = -1
    return out
