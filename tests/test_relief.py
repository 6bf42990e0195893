"""fhgraph.estimate(..., relief=): the relief of real planes in the joint estimate (issue 13)."""

import numpy as np
import pytest

import fhgraph
from fhgraph.metrics import epipolar_error
from fhgraph.simulate import simulate, simulate_sequence


def same(a, b):
    return np.array_equal(a.F, b.F) and all(np.array_equal(a.H[k], b.H[k]) for k in a.H) and \
        a.final_cost == b.final_cost and a.iterations == b.iterations


def test_relief_zero_is_the_papers_joint_estimate_exactly():
    sc = simulate(3, sigma=1.0, relief=1.0, rng=0)
    a = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    for relief in (0.0, 0, {}, {0: 0.0}):
        b = fhgraph.estimate(sc.x1, sc.x2, sc.labels, relief=relief)
        assert same(a, b) and b.relief == {0: 0.0, 1: 0.0, 2: 0.0}
    assert fhgraph.estimate(sc.x1, sc.x2, sc.labels, method="separate").relief == {}


@pytest.mark.parametrize("kwargs, error, text", [
    ({"relief": -1.0}, ValueError, "relief: expected a finite number of pixels >= 0"),
    ({"relief": float("nan")}, ValueError, "relief: expected a finite number"),
    ({"relief": "estimated"}, ValueError, "relief: expected a number of pixels >= 0, 'estimate'"),
    ({"relief": {5: 1.0}}, ValueError, r"relief: plane\(s\) \[5\] are not among the labelled planes \[0, 1\]"),
    ({"relief": {0: -2.0}}, ValueError, r"relief\[0\]: expected a finite number"),
    ({"relief": 1.0, "method": "separate"}, ValueError, "relief: only the joint model has plane relief"),
    ({"relief": "estimate", "method": "linear"}, ValueError, "relief: only the joint model"),
])
def test_bad_relief_names_the_argument(kwargs, error, text):
    sc = simulate(2, rng=1)
    with pytest.raises(error, match=text):
        fhgraph.estimate(sc.x1, sc.x2, sc.labels, **kwargs)


def test_a_dict_needs_labels_and_a_viewgraph_takes_no_dict():
    sc = simulate(2, rng=1)
    with pytest.raises(ValueError, match="relief: a dict plane id -> pixels needs labels"):
        fhgraph.estimate(sc.x1, sc.x2, None, relief={0: 1.0})
    with pytest.raises(ValueError, match="relief: a ViewGraph takes a number of pixels or 'estimate'"):
        fhgraph.ViewGraph(relief={0: 1.0})


def test_flat_planes_keep_tau_zero_in_at_least_95_percent():
    """The issue's criterion, at the joint estimate (the plane's v_k fitted): over 300 flat planes."""
    kept = []
    for seed in range(100):
        sc = simulate(3, sigma=0.5, points_per_plane=20, rng=1000 + seed)
        kept += [t == 0 for t in fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=0.5, relief="estimate").relief.values()]
    assert len(kept) == 300 and np.mean(kept) >= 0.95


def test_relief_is_found_where_it_is_and_measured():
    taus = []
    for seed in range(20):
        sc = simulate(2, sigma=0.5, points_per_plane=40, relief=1.0, rng=seed)
        r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=0.5, relief="estimate")
        taus += list(r.relief.values())
    taus = np.array(taus)
    assert np.mean(taus > 0) >= 0.9
    # v_k absorbs the relief's planar part: the estimate is of the rest, a bit below the drawn 1 px
    assert 0.7 < np.median(taus[taus > 0]) < 1.15


def test_large_relief_leaves_plane_points_their_epipolar_constraint_only():
    """tau -> infinity: a plane point's whitened residual keeps only its across component, which is
    its Sampson epipolar distance (14) (to first order: the match near the plane's homography)."""
    from fhgraph.geometry import sampson_F
    from fhgraph.geometry.relief import relief_directions, relief_whitening
    from fhgraph.geometry.sampson import HomographyTerm

    sc = simulate(2, sigma=1.0, relief=1.0, rng=7)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    for k, H in r.H.items():
        m = sc.labels == k
        u = relief_directions(r.F, H, sc.x1[m], sc.x2[m])
        res = HomographyTerm(sc.x1[m], sc.x2[m]).residuals(H)
        w = np.einsum("iab,bi->ia", relief_whitening(u, 1e12), res)
        np.testing.assert_allclose(np.linalg.norm(w, axis=1), np.sqrt(sampson_F(r.F, sc.x1[m], sc.x2[m])),
                                   rtol=0.2, atol=0.05)


def test_swapping_the_views_gives_the_transposed_estimate_and_the_same_relief():
    sc = simulate(2, sigma=0.5, points_per_plane=40, relief=1.0, rng=3)
    a = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=0.5, relief="estimate")
    b = fhgraph.estimate(sc.x2, sc.x1, sc.labels, sigma=0.5, relief="estimate")
    a0 = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=0.5)
    b0 = fhgraph.estimate(sc.x2, sc.x1, sc.labels, sigma=0.5)
    d = lambda F, G: np.linalg.norm(F / np.linalg.norm(F) - np.sign(np.sum(F * G)) * G / np.linalg.norm(G))
    # the paper's model under a swap differs only by the Sampson approximation; relief adds no more
    assert d(a.F, b.F.T) < 3 * d(a0.F, b0.F.T) + 1e-9
    for k in a.relief:
        assert b.relief[k] == pytest.approx(a.relief[k], rel=0.05, abs=1e-9)


def test_relief_widens_the_homography_uncertainty_and_the_fit_to_rough_planes_improves():
    """On rough planes the relief model adds variance along the epipolar lines: the predicted
    transfer covariance grows, and F is no worse than the paper's model (median over scenes)."""
    grew, err = [], {"SIMU": [], "RELIEF": []}
    for seed in range(20):
        sc = simulate(2, sigma=0.5, relief=1.5, rng=100 + seed)
        a = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=0.5)
        b = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=0.5, relief="estimate")
        x = sc.x1_true[sc.labels == 0]
        if b.relief[0] > 0:
            grew.append(np.trace(b.covariance_transfer(0, x).sum(0)) > np.trace(a.covariance_transfer(0, x).sum(0)))
        err["SIMU"].append(epipolar_error(a.F, sc.x1_true, sc.x2_true))
        err["RELIEF"].append(epipolar_error(b.F, sc.x1_true, sc.x2_true))
    assert len(grew) >= 15 and all(grew)
    assert np.median(err["RELIEF"]) < np.median(err["SIMU"])


def test_relief_in_a_viewgraph_and_the_calibrated_model():
    sq = simulate_sequence(3, 2, sigma=0.5, rng=2)
    g = fhgraph.ViewGraph(sigma=0.5, relief="estimate")
    for i, j in ((0, 1), (1, 2), (0, 2)):
        g.add_pair(i, j, sq.x[i], sq.x[j], sq.labels)
    res = g.optimize(links=())
    for (i, j), r in res.pairs.items():
        single = fhgraph.estimate(sq.x[i], sq.x[j], sq.labels, sigma=0.5, relief="estimate")
        assert r.relief == single.relief
        np.testing.assert_allclose(r.F, single.F, atol=1e-9)
    sc = simulate(2, sigma=0.5, points_per_plane=40, relief=1.5, rng=2)
    K = np.linalg.qr(sc.P1[:, :3].T)[1].T  # an upper-triangular factor is enough for the smoke check below
    K = np.diag([abs(K[0, 0]), abs(K[1, 1]), 1.0]) if K[2, 2] else np.eye(3)
    rc = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=0.5, relief="estimate", K=K)
    assert rc.R is not None and any(t > 0 for t in rc.relief.values())


def _flat_called_rough_plane():
    """A scene whose plane 0 has relief below the test's reach: called flat, along variance above the noise."""
    for seed in range(200):
        sc = simulate(2, sigma=0.5, relief=0.35, rng=300 + seed)
        r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=0.5, relief="estimate")
        sol = r._solution()
        if r.relief[0] == 0 and sol.unmodelled.get(0, 0) > 0:
            return sc, r, sol
    raise AssertionError("no scene with a plane called flat above its noise")


def test_covariance_adds_the_along_variance_of_planes_called_flat_as_gtsam_linearizes_them():
    """The sandwich term of a plane called flat (fhgraph.uncertainty's module docstring) from GTSAM's own
    whitened Jacobian of that plane's factor: sum_i A_i^T (t^2 / sigma^2) u_i u_i^T A_i, rows i and N + i of
    point i; and the covariance grows by P B P, nothing elsewhere."""
    import gtsam
    from fhgraph.geometry.relief import plane_relief_parts

    sc, r, sol = _flat_called_rough_plane()
    problem = sol.problem
    values = problem.values(sol.params)
    offsets, o = {}, 0
    for _, key, d in sol.variables():
        offsets[key] = (o, d)
        o += d
    g = problem.graph(with_priors=False)
    Fn, Hn = problem.FH(sol.params)
    B = np.zeros((o, o))
    for k, t2 in sol.unmodelled.items():
        v_key = dict((name, key) for name, key, _ in sol.variables())[f"v[{k}]"]
        (plane_factor,) = [g.at(i) for i in range(g.size()) if v_key in g.at(i).keys()]
        A, _ = plane_factor.linearize(values).jacobian()
        n = A.shape[0] // 2
        cols = np.concatenate([np.arange(offsets[key][0], offsets[key][0] + offsets[key][1])
                               for key in plane_factor.keys()])
        m = problem.data.masks()[1][k]
        _, u = plane_relief_parts(Fn, np.broadcast_to(Hn[k], (n, 3, 3)), problem.data.x1[m], problem.data.x2[m])
        sigma = problem.noise.sigma_of(k)
        for i in range(n):
            a = A[[i, n + i]].T @ u[i]
            B[np.ix_(cols, cols)] += (t2 / sigma**2) * np.outer(a, a)
    np.testing.assert_allclose(sol._unmodelled_information(), B, rtol=1e-6, atol=1e-9 * np.abs(B).max())
    plain = gtsam.Marginals(problem.graph(), values)
    var = sol.variables()
    jm = plain.jointMarginalCovariance(gtsam.KeyVector([k for _, k, _ in var]))
    P = np.block([[jm.at(a, b) for _, b, _ in var] for _, a, _ in var])
    np.testing.assert_allclose(sol.parameter_covariance(), P + P @ B @ P, rtol=1e-6, atol=1e-12 * np.abs(P).max())
    assert np.trace(r.covariance_transfer(0, sc.x1_true[sc.labels == 0]).sum(0)) > 0


def test_planes_fitted_with_relief_or_without_the_estimate_get_the_plain_covariance():
    sc = simulate(2, sigma=0.5, relief=0.0, rng=3)
    a = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=0.5)
    assert a._solution().unmodelled == {}
    b = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=0.5, relief=0.4)  # given: modelled, nothing added
    assert b._solution().unmodelled == {}
    rough = simulate(2, sigma=0.5, relief=2.0, points_per_plane=40, rng=4)
    c = fhgraph.estimate(rough.x1, rough.x2, rough.labels, sigma=0.5, relief="estimate")
    assert all(t > 0 for t in c.relief.values()) and c._solution().unmodelled == {}
