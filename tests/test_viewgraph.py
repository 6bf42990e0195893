import pickle

import numpy as np
import pytest

import fhgraph
from fhgraph.geometry import project
from fhgraph.metrics import epipolar_error, transfer_error
from fhgraph.simulate import simulate_sequence


def build(sq, pairs=None, **kw):
    g = fhgraph.ViewGraph(**kw)
    V = len(sq.P)
    for i, j in pairs or [(i, j) for i in range(V) for j in range(i + 1, V)]:
        g.add_pair(i, j, sq.x[i], sq.x[j], sq.labels, tracks=np.arange(len(sq.labels)))
    return g


def errors(res, sq):
    fe = np.mean([epipolar_error(r.F, sq.x_true[i], sq.x_true[j]) for (i, j), r in res.pairs.items()])
    he = np.mean([transfer_error(r.H[k], sq.x_true[i][sq.labels == k], sq.x_true[j][sq.labels == k])
                  for (i, j), r in res.pairs.items() for k in r.H])
    return fe, he


@pytest.mark.parametrize("links", [("homography",), ("transfer",), ("homography", "transfer")])
def test_noise_free_sequence_is_recovered_exactly_by_the_linked_graph(links):
    sq = simulate_sequence(4, 2, sigma=0.0, step_degrees=20, rng=3)
    res = build(sq).optimize(links=links)
    assert res.links["homography" if "homography" in links else "transfer"] > 0
    fe, he = errors(res, sq)
    assert fe < 1e-8 and he < 1e-8
    for r in res.pairs.values():
        assert max(fhgraph.metrics.compatibility(H, r.F) for H in r.H.values()) < 1e-10


def test_unlinked_graph_equals_per_pair_estimates():
    sq = simulate_sequence(3, 2, sigma=1.0, rng=4)
    res = build(sq).optimize(links=())
    for (i, j), r in res.pairs.items():
        one = fhgraph.estimate(sq.x[i], sq.x[j], sq.labels)
        np.testing.assert_allclose(r.F, one.F, atol=1e-7)
        np.testing.assert_allclose(r.covariance_F(), one.covariance_F(), rtol=1e-4, atol=1e-14)
    assert res.links == {"homography": 0, "transfer": 0, "pose": 0}
    assert res.iterations == 0 and str(res.status) == "converged"  # nothing to solve beyond the pairs


def test_homography_links_improve_H_on_average():
    gains = []
    for seed in range(4):
        sq = simulate_sequence(4, 2, sigma=0.0, rng=10 + seed).with_noise(1.0, seed)
        _, h0 = errors(build(sq).optimize(links=()), sq)
        _, h1 = errors(build(sq).optimize(links=("homography",)), sq)
        gains.append(h1 / h0)
    assert np.mean(gains) < 0.99


def test_collinear_centres_are_detected_for_transfer():
    """Forward motion: the camera centres lie on a line, so transfer is degenerate and skipped."""
    rng = np.random.default_rng(0)
    X = np.vstack([rng.uniform(-3, 3, (40, 3)), np.column_stack([rng.uniform(-3, 3, (30, 2)), np.zeros(30)])])
    labels = np.r_[-np.ones(40, int), np.zeros(30, int)]
    Ps = []
    for v in range(3):
        C = np.array([0.2, 0.1, 12.0 - 1.5 * v])  # moving along the optical axis
        R = np.diag([1.0, -1.0, -1.0])  # looking down -z
        Ps.append(np.diag([300, 300, 1.0]) @ R @ np.hstack([np.eye(3), -C[:, None]]))
    xs = [project(P, X) + 0.3 * rng.standard_normal((len(X), 2)) for P in Ps]
    g = fhgraph.ViewGraph()
    for i, j in [(0, 1), (1, 2), (0, 2)]:
        g.add_pair(i, j, xs[i], xs[j], labels, tracks=np.arange(len(X)))
    res = g.optimize(links=("transfer",))
    assert res.links["transfer"] == 0
    assert res.skipped and "camera centres nearly collinear" in res.skipped[0][1]


def test_linked_pairs_answer_covariance_queries_and_pickle():
    sq = simulate_sequence(3, 1, sigma=1.0, rng=5)
    res = build(sq).optimize()
    r = res.pairs[(0, 2)]
    C = r.covariance_H(0)
    w = np.linalg.eigvalsh(C)
    assert w.min() > -1e-12 * w.max()
    r2 = pickle.loads(pickle.dumps(r))
    np.testing.assert_allclose(r2.covariance_transfer(0, sq.x[0][:3]), r.covariance_transfer(0, sq.x[0][:3]))
    # links add information: linked covariance below the pair's own
    one = fhgraph.estimate(sq.x[0], sq.x[2], sq.labels)
    assert np.trace(r.covariance_transfer(0, sq.x[0][:5]).sum(0)) < np.trace(one.covariance_transfer(0, sq.x[0][:5]).sum(0))


def test_split_weighting_needs_tracks_and_misuse():
    sq = simulate_sequence(3, 1, sigma=1.0, rng=6)
    g = fhgraph.ViewGraph()
    g.add_pair(0, 1, sq.x[0], sq.x[1], sq.labels)
    with pytest.raises(ValueError, match="weighting: 'split' needs tracks for every pair; pair \\(0, 1\\) has none"):
        g.optimize(weighting="split")
    with pytest.raises(ValueError, match="the pair \\(0, 1\\) is already in the graph"):
        g.add_pair(1, 0, sq.x[1], sq.x[0], sq.labels)
    with pytest.raises(ValueError, match="i, j: expected two different views"):
        g.add_pair(2, 2, sq.x[1], sq.x[0], sq.labels)
    with pytest.raises(ValueError, match="links: expected 'homography', 'transfer' and/or 'pose'"):
        g.optimize(links=("trifocal",))
    with pytest.raises(ValueError, match="ViewGraph: no pairs"):
        fhgraph.ViewGraph().optimize()


def test_weightings_lower_the_information_in_order():
    """none > track > split in information; for an all-pairs graph of 4 views every observation is
    used by m = 3 pairs, so the data terms are scaled by 1, 2/4 and 1/3."""
    sq = simulate_sequence(4, 1, sigma=1.0, rng=7)
    x = sq.x[0][:4]
    tr = {w: np.trace(build(sq).optimize(links=(), weighting=w).pairs[(0, 1)].covariance_transfer(0, x).sum(0))
          for w in ("none", "track", "split")}
    # unlinked: the covariance scales exactly by 1 / w
    assert tr["track"] / tr["none"] == pytest.approx(2.0, rel=0.05)
    assert tr["split"] / tr["none"] == pytest.approx(3.0, rel=0.05)


def test_track_weighting_is_calibrated_by_monte_carlo():
    sq = simulate_sequence(4, 2, points_per_plane=30, off_plane_points=30, step_degrees=15, sigma=0, rng=0)
    rng = np.random.default_rng(1)
    m = sq.labels == 0
    xq, yq = sq.x_true[0][m][:3], sq.x_true[1][m][:3]
    err, cov = [], []
    for _ in range(40):
        s = sq.with_noise(1.0, rng)
        r = build(s).optimize(weighting="track").pairs[(0, 1)]
        y = np.column_stack([xq, np.ones(3)]) @ r.H[0].T
        err.append(y[:, :2] / y[:, 2:] - yq)
        cov.append(r.covariance_transfer(0, xq))
    err, cov = np.array(err), np.array(cov)
    ratio = np.mean([(err[:, q] ** 2).sum(1).mean() / np.trace(cov[:, q].mean(0)) for q in range(3)])
    assert 0.65 < ratio < 1.4  # 40 draws: about +-25% sampling spread; "none" gives 1.7, "split" 0.6


# -- issue 14, item 3: a pair added as (j, i) keeps its priors on the right views ------------------
def _e1(F):
    v = np.linalg.svd(F)[2][-1]  # F e1 = 0
    return v[:2] / v[2]


@pytest.mark.parametrize("seed", [0, 2, 4])
@pytest.mark.parametrize("homogeneous", [False, True])
def test_reversed_pair_puts_the_epipole_prior_on_view_2_of_the_pair_as_given(seed, homogeneous):
    """add_pair(1, 0, x_b, x_a) with a prior on e2 (the epipole in view a = 0) is estimate(x_b, x_a, prior)."""
    from fhgraph.simulate import simulate

    sc = simulate(1, sigma=1.0, rng=seed)
    xa, xb, labels = sc.x1, sc.x2, sc.labels
    e = np.linalg.svd(sc.F)[2][-1]  # the epipole in view a: sc.F e = 0
    mean = e[:2] / e[2] + np.array([30.0, -20.0])  # 36 px from the truth, sigma 2 px: the prior moves it
    prior = (fhgraph.EpipolePrior(np.r_[mean, 1.0], 1e-12 * np.eye(2)) if homogeneous else
             fhgraph.EpipolePrior(mean, 4.0 * np.eye(2)))
    ref = fhgraph.estimate(xb, xa, labels, priors=[prior])
    g = fhgraph.ViewGraph()
    g.add_pair(1, 0, xb, xa, labels, priors=[prior])
    r = g.optimize(links=()).pairs[(0, 1)]
    free = fhgraph.estimate(xb, xa, labels)
    moved = np.linalg.norm(ref.e2[:2] / ref.e2[2] - free.e2[:2] / free.e2[2])
    assert moved > 5.0  # the prior matters
    # the same ML problem seen from the other side (the plane's Sampson error is not exactly symmetric)
    assert np.linalg.norm(_e1(r.F) - ref.e2[:2] / ref.e2[2]) < 1e-3 * moved
    assert r.prior_cost == pytest.approx(ref.prior_cost, rel=1e-2) and r.prior_cost > 0
    assert r.final_cost == pytest.approx(ref.final_cost, rel=1e-2)


def test_reversed_pair_puts_the_homography_prior_on_the_inverse():
    sq = simulate_sequence(2, 1, sigma=1.0, rng=7)
    xa, xb, labels = sq.x[0], sq.x[1], sq.labels
    shift = np.array([[1, 0, 8.0], [0, 1, -5.0], [0, 0, 1]])
    prior = fhgraph.HomographyPrior(0, shift @ sq.H(1, 0, 0), 0.3)  # view b -> view a, 9 px off
    ref = fhgraph.estimate(xb, xa, labels, priors=[prior])
    g = fhgraph.ViewGraph()
    g.add_pair(1, 0, xb, xa, labels, priors=[prior])
    r = g.optimize(links=()).pairs[(0, 1)]
    m = labels == 0
    free = fhgraph.estimate(xb, xa, labels)
    moved = transfer_error(free.H[0], xb[m], project(np.hstack([ref.H[0], np.zeros((3, 1))]),
                                                     np.column_stack([xb[m], np.ones(m.sum())])))
    assert moved > 2.0
    y = project(np.hstack([np.linalg.inv(r.H[0]), np.zeros((3, 1))]), np.column_stack([xb[m], np.ones(m.sum())]))
    assert transfer_error(ref.H[0], xb[m], y) < 1e-3 * moved
    assert r.prior_cost == pytest.approx(ref.prior_cost, rel=1e-2) and r.prior_cost > 0


def test_pair_results_report_their_prior_cost():
    sq = simulate_sequence(3, 1, sigma=1.0, rng=5)
    g = build(sq, pairs=[(0, 1), (1, 2)])
    g.add_pair(0, 2, sq.x[0], sq.x[2], sq.labels, tracks=np.arange(len(sq.labels)),
               priors=[fhgraph.HomographyPrior(0, sq.H(0, 2, 0), 0.5)])
    res = g.optimize()
    ref = fhgraph.estimate(sq.x[0], sq.x[2], sq.labels, priors=[fhgraph.HomographyPrior(0, sq.H(0, 2, 0), 0.5)])
    assert res.pairs[(0, 1)].prior_cost == 0.0
    assert res.pairs[(0, 2)].prior_cost > 0.0
    assert res.pairs[(0, 2)].prior_cost == pytest.approx(ref.prior_cost, rel=0.5)  # moved by the links


def test_a_prior_that_cannot_be_swapped_is_refused_on_a_reversed_pair():
    class Mine:
        def factors(self, problem):
            return []

    sq = simulate_sequence(2, 1, sigma=1.0, rng=7)
    g = fhgraph.ViewGraph()
    g.add_pair(0, 1, sq.x[0], sq.x[1], sq.labels, priors=[Mine()])  # stored as given: fine
    with pytest.raises(TypeError, match=r"^priors: the pair \(2, 1\) is stored as \(1, 2\) with its views "
                                        r"exchanged, and Mine cannot say what it means"):
        g.add_pair(2, 1, sq.x[0], sq.x[1], sq.labels, priors=[Mine()])


# -- issue 14, validation -----------------------------------------------------------------------------
def test_add_pair_and_optimize_arguments_are_checked():
    sq = simulate_sequence(3, 1, sigma=1.0, rng=5)
    g = fhgraph.ViewGraph()
    with pytest.raises(TypeError, match="^priors: expected a list of fhgraph prior objects, got int$"):
        g.add_pair(0, 1, sq.x[0], sq.x[1], sq.labels, priors=5)
    with pytest.raises(TypeError, match="^priors: expected fhgraph prior objects, got str$"):
        g.add_pair(0, 1, sq.x[0], sq.x[1], sq.labels, priors=["x"])
    n = len(sq.labels)
    with pytest.raises(ValueError, match=rf"^tracks: expected \({n},\) integer track ids, got dtype float64$"):
        g.add_pair(0, 1, sq.x[0], sq.x[1], sq.labels, tracks=np.arange(n, dtype=float))
    g = build(sq)
    with pytest.raises(ValueError, match=r"^min_transfer_angle: expected a number of degrees in \[0, 180\), got nan$"):
        g.optimize(min_transfer_angle=float("nan"))
    with pytest.raises(TypeError, match="^links: expected 'homography', 'transfer' or a list of them, got int$"):
        g.optimize(links=5)
    with pytest.raises(ValueError, match=r"^links: expected 'homography', 'transfer' and/or 'pose', got \['homographies'\]$"):
        g.optimize(links="homographies")
    one = g.optimize(links="homography")  # a single string is one link type
    assert one.links == g.optimize(links=("homography",)).links and one.links["homography"] > 0


def test_epipole_prior_arguments_name_themselves():
    with pytest.raises(TypeError, match="^e2: expected numbers, got str 'ab'$"):
        fhgraph.EpipolePrior("ab", np.eye(2))
    with pytest.raises(TypeError, match="^cov: expected numbers, got str 'ab'$"):
        fhgraph.EpipolePrior([1.0, 2.0], "ab")
    with pytest.raises(TypeError, match="^H: expected numbers, got list"):
        fhgraph.HomographyPrior(0, [[1, 2], [3]], 1.0)


# -- issue 14, item 6: link residuals per triplet, flagged above 3 sigma --------------------------
def test_inconsistent_tracks_are_flagged_by_their_link_residual():
    sq = simulate_sequence(3, 2, sigma=1.0, step_degrees=20, rng=3)
    n = len(sq.labels)
    clean = build(sq).optimize(links=("homography", "transfer"))
    assert clean.flagged == [] and set(clean.link_rms) == {(0, 1, 2)}
    assert 0.3 < clean.link_rms[(0, 1, 2)]["transfer"] < 2.0  # about sigma for consistent tracks
    g = fhgraph.ViewGraph()
    tracks = np.arange(n)
    off = np.flatnonzero(sq.labels < 0)
    bad = tracks.copy()
    bad[off] = np.roll(tracks[off], 1)  # pair (1, 2) joins each off-plane point to another one's track
    for i, j in [(0, 1), (0, 2), (1, 2)]:
        g.add_pair(i, j, sq.x[i], sq.x[j], sq.labels, tracks=bad if (i, j) == (1, 2) else tracks)
    res = g.optimize(links=("homography", "transfer"))
    assert res.flagged == [(0, 1, 2)]
    assert res.link_rms[(0, 1, 2)]["transfer"] > 3.0


def test_the_old_link_switch_still_works_and_warns():
    sq = simulate_sequence(3, 2, sigma=0.5, rng=3)
    g = build(sq)
    with pytest.warns(DeprecationWarning, match="links=()"):
        old = g.optimize(False)
    new = g.optimize(links=())
    assert old.links == new.links == {"homography": 0, "transfer": 0, "pose": 0}
    for k in new.pairs:
        np.testing.assert_array_equal(old.pairs[k].F, new.pairs[k].F)
    with pytest.raises(TypeError, match="link: expected True or False"):
        g.optimize("no")
