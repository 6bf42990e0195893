"""Multi-plane labelling by energy minimization (PEARL, Isack and Boykov, IJCV 2012).

The matches are labelled with one of K candidate homographies or with "no plane" by minimizing

    E(L) = sum_i D_i(L_i) + sum_(i,j) w_ij [L_i != L_j] + beta * (number of planes used)

* data: D_i(k) = S_H,k(i) / sigma^2 for a plane (the Sampson error (15) in units of the noise) when
  that passes the plane's inlier test (below chi2_2(level)), else a cap (5 chi2_2(level)); the
  constant D_i(none) = chi2_2(level) for "no plane"; the cap for every plane at a match that failed
  the epipolar test (it stays off every plane). The data costs come from the caller
  (:func:`fhgraph.planes.detect_planes`); this module only minimizes;
* smoothness (Potts): neighbours in the 4-dimensional space of matches (x1, x2) prefer one label;
  w_ij = lambda exp(-d_ij^2 / rho^2), d_ij their distance, rho the median distance of a match to its
  k-th neighbour. Wrong matches are far from every other match in that space (their x2 is unrelated
  to their x1), so they hardly couple;
* label cost: each plane used costs beta, so a plane must explain enough matches to exist.

The minimization alternates alpha-expansion moves (Boykov, Veksler and Zabih 2001; each move is a
minimum cut, computed by ``scipy.sparse.csgraph.maximum_flow``), a greedy removal of planes whose
label cost is not paid back, and a refit of every used plane's homography to its matches; it stops
when the energy no longer decreases. The candidates are the planes of the sequential search plus
homographies compatible with F through 3 matches drawn from small neighbourhoods (nearby matches
tend to lie on one plane), so planes that the sequential search merged can be separated.
"""

from __future__ import annotations

import numpy as np

__all__ = ["neighbour_graph", "alpha_expansion", "energy", "minimize"]

_MAX_CAPACITY = 2**30  # scipy's maximum_flow takes int32 capacities; the total flow must fit too


def neighbour_graph(Z: np.ndarray, k: int, smoothness: float):
    """Edges (i, j, w) of the symmetric k-nearest-neighbour graph of the rows of Z (n, d), i < j."""
    from scipy.spatial import cKDTree

    n = len(Z)
    k = min(int(k), n - 1)
    if k < 1 or smoothness == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    dist, nb = cKDTree(Z).query(Z, k + 1)  # the first neighbour is the point itself
    dist, nb = dist[:, 1:], nb[:, 1:]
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
    data = float(D[labels, np.arange(D.shape[1])].sum())
    smooth = float(np.sum(w[labels[ei] != labels[ej]]))
    used = np.unique(labels)
    return data + smooth + label_cost * int(np.sum(used != free))


def alpha_expansion(labels, alpha: int, D, ei, ej, w) -> np.ndarray:
    """The labelling within one alpha-expansion of ``labels`` of least data + smoothness energy.

    Binary variable x_i = 1: i takes alpha, 0: it keeps its label. For Potts terms the move energy is
    submodular and is minimized exactly by a minimum s-t cut (Kolmogorov and Zabih 2004): node i on
    the source side <=> x_i = 0.
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import breadth_first_order, maximum_flow

    n = len(labels)
    idx = np.arange(n)
    lp, lq = labels[ei], labels[ej]
    V00 = w * (lp != lq)
    V01 = w * (lp != alpha)
    V10 = w * (lq != alpha)
    # E = const + sum_i a_i x_i + sum_(i,j) (V01 + V10 - V00) (1 - x_i) x_j, with V11 = 0
    a = D[alpha] - D[labels, idx]
    np.add.at(a, ei, V10 - V00)
    np.add.at(a, ej, -V10)
    pair = V01 + V10 - V00
    s, t = n, n + 1
    pos = a > 0
    rows = np.concatenate([np.full(int(pos.sum()), s), idx[~pos], ei])
    cols = np.concatenate([idx[pos], np.full(int((~pos).sum()), t), ej])
    caps = np.concatenate([a[pos], -a[~pos], pair])
    total = float(caps.sum())
    scale = min(1e4, _MAX_CAPACITY / total) if total > 0 else 1.0
    cap = np.round(caps * scale).astype(np.int64)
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
    out = labels.copy()
    out[take[:n]] = alpha
    return out


def minimize(data, fit, hypotheses: list, init: np.ndarray, ei, ej, w, label_cost: float, gen,
             max_rounds: int = 10):
    """PEARL: labels (n,) (-1 = no plane, else the index of a hypothesis) and the refitted hypotheses.

    ``data(Hs)`` gives the (len(Hs) + 1, n) data costs with the last row for "no plane";
    ``fit(mask)`` refits a homography to the matches of a mask (or None); ``init`` are starting labels.
    """
    Hs = list(hypotheses)
    K = len(Hs)
    free = K
    D = data(Hs)
    labels = np.where(init < 0, free, init).astype(np.int64)
    en = energy(labels, D, ei, ej, w, label_cost, free)
    for _ in range(max_rounds):
        start = en
        for alpha in gen.permutation(K + 1):
            new = alpha_expansion(labels, int(alpha), D, ei, ej, w)
            e_new = energy(new, D, ei, ej, w, label_cost, free)
            if e_new < en - 1e-9 * max(abs(en), 1.0):  # label costs: an expansion must pay for a new plane
                labels, en = new, e_new
        for k in np.unique(labels):  # drop planes whose label cost is not paid back
            if k == free:
                continue
            m = labels == k
            Dk = D[:, m].copy()
            Dk[k] = np.inf
            new = labels.copy()
            new[m] = np.argmin(Dk, axis=0)
            e_new = energy(new, D, ei, ej, w, label_cost, free)
            if e_new < en:
                labels, en = new, e_new
        refits = list(Hs)
        for k in np.unique(labels):
            if k != free:
                H = fit(labels == k)
                if H is not None:
                    refits[k] = H
        D_new = data(refits)
        e_new = energy(labels, D_new, ei, ej, w, label_cost, free)
        if e_new < en:  # least-squares refits need not lower the truncated costs: kept only when they do
            Hs, D, en = refits, D_new, e_new
        if en >= start - 1e-9 * max(abs(start), 1.0):
            break
    return np.where(labels == free, -1, labels), Hs
