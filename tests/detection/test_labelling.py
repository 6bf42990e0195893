"""The energy labelling of fhgraph.detection.labelling: exact alpha-expansion moves, descent, the graph."""

import itertools

import numpy as np
import pytest

from fhgraph.detection import labelling as lab


def random_problem(rng, n=9, labels=3, p_edge=0.4):
    D = rng.uniform(0.0, 5.0, (labels, n))
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n) if rng.random() < p_edge]
    ei = np.array([p[0] for p in pairs], dtype=np.int64)
    ej = np.array([p[1] for p in pairs], dtype=np.int64)
    w = rng.uniform(0.0, 3.0, len(pairs))
    return D, ei, ej, w


@pytest.mark.parametrize("seed", range(12))
def test_alpha_expansion_is_the_best_move_by_brute_force(seed):
    """The min-cut move equals the best of all 2^n expansion moves (data + Potts smoothness)."""
    rng = np.random.default_rng(seed)
    D, ei, ej, w = random_problem(rng)
    n = D.shape[1]
    current = rng.integers(0, D.shape[0], n)
    alpha = int(rng.integers(0, D.shape[0]))
    move = lab.alpha_expansion(current, alpha, D, ei, ej, w)
    assert set(np.flatnonzero(move != current)) <= set(np.flatnonzero(move == alpha))
    best = np.inf
    for bits in itertools.product([0, 1], repeat=n):
        cand = np.where(np.array(bits, bool), alpha, current)
        best = min(best, lab.energy(cand, D, ei, ej, w, 0.0, -1))
    assert lab.energy(move, D, ei, ej, w, 0.0, -1) == pytest.approx(best, abs=1e-3)


def test_minimize_never_raises_the_energy_and_reaches_a_fixed_point():
    rng = np.random.default_rng(3)
    D, ei, ej, w = random_problem(rng, n=40, labels=5, p_edge=0.1)
    free = D.shape[0] - 1

    def data(Hs):
        return D

    init = np.full(D.shape[1], -1)
    e0 = lab.energy(np.full(D.shape[1], free), D, ei, ej, w, 2.0, free)
    out, _ = lab.minimize(data, lambda m: None, [None] * free, init, ei, ej, w, 2.0, rng)
    L = np.where(out < 0, free, out)
    e1 = lab.energy(L, D, ei, ej, w, 2.0, free)
    assert e1 <= e0
    for alpha in range(D.shape[0]):  # no single expansion lowers it further (without new label costs)
        move = lab.alpha_expansion(L, alpha, D, ei, ej, w)
        assert lab.energy(move, D, ei, ej, w, 2.0, free) >= e1 - 1e-3 or alpha not in L


def test_neighbour_graph_edges_are_unique_symmetric_pairs_with_bounded_weights():
    rng = np.random.default_rng(0)
    Z = rng.normal(size=(60, 4))
    i, j, w = lab.neighbour_graph(Z, 5, 2.0)
    assert np.all(i < j)
    assert len(set(zip(i.tolist(), j.tolist()))) == len(i)
    assert np.all((w > 0) & (w <= 2.0))
    # every point is joined to its nearest neighbour
    d = np.linalg.norm(Z[:, None] - Z[None], axis=2)
    np.fill_diagonal(d, np.inf)
    nn = d.argmin(axis=1)
    pairs = set(zip(i.tolist(), j.tolist()))
    assert all((min(a, b), max(a, b)) in pairs for a, b in enumerate(nn))
    assert len(lab.neighbour_graph(Z, 5, 0.0)[0]) == 0


@pytest.mark.parametrize("seed", range(40))
def test_bk_and_scipy_moves_give_the_same_labels(seed):
    """PyMaxflow's Boykov-Kolmogorov cut and scipy's Dinic max-flow return the same move, ties included
    (rounded data and weights make many minimum cuts of equal cost)."""
    rng = np.random.default_rng(seed)
    n, L = int(rng.integers(5, 300)), int(rng.integers(2, 6))
    D = np.round(rng.uniform(0, 5, (L, n)), int(rng.integers(0, 3)))
    i, j = rng.integers(0, n, 3 * n), rng.integers(0, n, 3 * n)
    key = np.unique(i[i < j] * n + j[i < j])
    ei, ej = key // n, key % n
    w = np.round(rng.uniform(0, 3, len(ei)), 1)
    cur = rng.integers(0, L, n)
    alpha = int(rng.integers(0, L))
    bk = lab.alpha_expansion(cur, alpha, D, ei, ej, w, backend="bk")
    sp = lab.alpha_expansion(cur, alpha, D, ei, ej, w, backend="scipy")
    np.testing.assert_array_equal(bk, sp)
    with pytest.raises(ValueError, match="backend: expected 'bk' or 'scipy'"):
        lab.alpha_expansion(cur, alpha, D, ei, ej, w, backend="networkx")


@pytest.mark.parametrize("seed", range(15))
def test_expansion_gain_bound_bounds_every_expansion(seed):
    """No alpha-expansion (brute force over all 2^n) lowers the energy, label costs included, by more
    than the bound: so the moves that minimize skips would have been rejected."""
    rng = np.random.default_rng(100 + seed)
    D, ei, ej, w = random_problem(rng, n=9, labels=4)
    free, beta = D.shape[0] - 1, float(rng.uniform(0.0, 4.0))
    current = rng.integers(0, D.shape[0], 9)
    e0 = lab.energy(current, D, ei, ej, w, beta, free)
    for alpha in range(D.shape[0]):
        best = max(e0 - lab.energy(np.where(np.array(bits, bool), alpha, current), D, ei, ej, w, beta, free)
                   for bits in itertools.product([0, 1], repeat=9))
        bound = lab.expansion_gain_bound(current, alpha, D, ei, ej, w, beta, free)
        assert best <= bound + 1e-9


def test_hypothesis_errors_equal_the_geometry_kernel():
    """detection's Sampson kernel gives sampson_H_batch's values (inf where those are NaN or < 0)."""
    from fhgraph.detection.support import hypothesis_errors
    from fhgraph.geometry.sampson import sampson_H_batch

    rng = np.random.default_rng(0)
    x1, x2 = rng.normal(size=(300, 2)), rng.normal(size=(300, 2))
    H = rng.normal(size=(40, 3, 3))
    H[0, 2] = 0.0  # degenerate at every match: J J^T singular
    ref = sampson_H_batch(H, x1, x2)
    ref = np.where(np.isfinite(ref) & (ref >= 0), ref, np.inf)
    np.testing.assert_allclose(hypothesis_errors(H, np.column_stack([x1, np.ones(300)]), x2), ref, rtol=1e-13)
