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
    res = build(sq).optimize(True, links=links)
    assert res.links["homography" if "homography" in links else "transfer"] > 0
    fe, he = errors(res, sq)
    assert fe < 1e-8 and he < 1e-8
    for r in res.pairs.values():
        assert max(fhgraph.metrics.compatibility(H, r.F) for H in r.H.values()) < 1e-10


def test_unlinked_graph_equals_per_pair_estimates():
    sq = simulate_sequence(3, 2, sigma=1.0, rng=4)
    res = build(sq).optimize(False)
    for (i, j), r in res.pairs.items():
        one = fhgraph.estimate(sq.x[i], sq.x[j], sq.labels)
        np.testing.assert_allclose(r.F, one.F, atol=1e-7)
        np.testing.assert_allclose(r.covariance_F(), one.covariance_F(), rtol=1e-4, atol=1e-14)
    assert res.links == {"homography": 0, "transfer": 0}
    assert res.iterations == 0 and str(res.status) == "converged"  # nothing to solve beyond the pairs


def test_homography_links_improve_H_on_average():
    gains = []
    for seed in range(4):
        sq = simulate_sequence(4, 2, sigma=0.0, rng=10 + seed).with_noise(1.0, seed)
        _, h0 = errors(build(sq).optimize(False), sq)
        _, h1 = errors(build(sq).optimize(True, links=("homography",)), sq)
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
    res = g.optimize(True, links=("transfer",))
    assert res.links["transfer"] == 0
    assert res.skipped and "camera centres nearly collinear" in res.skipped[0][1]


def test_linked_pairs_answer_covariance_queries_and_pickle():
    sq = simulate_sequence(3, 1, sigma=1.0, rng=5)
    res = build(sq).optimize(True)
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
    with pytest.raises(ValueError, match="links: expected 'homography' and/or 'transfer'"):
        g.optimize(links=("trifocal",))
    with pytest.raises(ValueError, match="ViewGraph: no pairs"):
        fhgraph.ViewGraph().optimize()


def test_weightings_lower_the_information_in_order():
    """none > track > split in information; for an all-pairs graph of 4 views every observation is
    used by m = 3 pairs, so the data terms are scaled by 1, 2/4 and 1/3."""
    sq = simulate_sequence(4, 1, sigma=1.0, rng=7)
    x = sq.x[0][:4]
    tr = {w: np.trace(build(sq).optimize(False, weighting=w).pairs[(0, 1)].covariance_transfer(0, x).sum(0))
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
        r = build(s).optimize(True, weighting="track").pairs[(0, 1)]
        y = np.column_stack([xq, np.ones(3)]) @ r.H[0].T
        err.append(y[:, :2] / y[:, 2:] - yq)
        cov.append(r.covariance_transfer(0, xq))
    err, cov = np.array(err), np.array(cov)
    ratio = np.mean([(err[:, q] ** 2).sum(1).mean() / np.trace(cov[:, q].mean(0)) for q in range(3)])
    assert 0.65 < ratio < 1.4  # 40 draws: about +-25% sampling spread; "none" gives 1.7, "split" 0.6
