"""ViewGraph(K=...): calibrated pairs (R, t, n_k) and the relative poses chained around triplets ("pose" links)."""

import numpy as np
import pytest

import fhgraph
from fhgraph.geometry.essential import angle_deg, intrinsics_from_camera, relative_pose, rotation_angle_deg
from fhgraph.graph.links import pose_composition_factor
from fhgraph.simulate import simulate_sequence


def _graph(sq, sigma, **kw):
    K = {v: intrinsics_from_camera(sq.P[v], sq.X)[0] for v in range(len(sq.P))}
    g = fhgraph.ViewGraph(sigma=sigma, K=K, **kw)
    for i in range(len(sq.P)):
        for j in range(i + 1, len(sq.P)):
            g.add_pair(i, j, sq.x[i], sq.x[j], sq.labels)
    return g


def _rotation_errors(sq, out):
    return [rotation_angle_deg(r.R, relative_pose(sq.P[i], sq.P[j], sq.X)[0]) for (i, j), r in out.pairs.items()]


@pytest.mark.parametrize("links", [(), ("homography",), ("pose",), ("homography", "pose")])
def test_noise_free_sequence_gives_the_true_poses(links):
    sq = simulate_sequence(4, 2, sigma=0.0, rng=1)
    out = _graph(sq, 1e-3).optimize(links=links)
    for (i, j), r in out.pairs.items():
        R, t, _ = relative_pose(sq.P[i], sq.P[j], sq.X)
        assert rotation_angle_deg(r.R, R) < 1e-7 and angle_deg(r.t, t) < 1e-7
        assert r.parameterization == "calibrated" and set(r.n) == set(r.H) and r.E is not None
    assert out.links["pose"] == (4 if "pose" in links else 0)


def test_pose_links_lower_the_rotation_error():
    """4 views, all 6 pairs, sigma 0.5 px, 10 sequences: the median rotation error of the pairs
    (median over sequences) is lower with the triplets' poses chained (measured 0.33 -> 0.19 deg)."""
    indep, linked = [], []
    for seed in range(10):
        sq = simulate_sequence(4, 2, sigma=0.5, rng=seed)
        g = _graph(sq, 0.5)
        indep.append(np.median(_rotation_errors(sq, g.optimize(links=()))))
        linked.append(np.median(_rotation_errors(sq, g.optimize(links=("pose",)))))
    assert np.median(linked) < 0.8 * np.median(indep)


def test_pose_link_is_zero_for_consistent_poses_and_its_jacobian_matches_differences():
    import gtsam

    rng = np.random.default_rng(3)
    Rs = [gtsam.Rot3.Expmap(rng.normal(scale=0.3, size=3)) for _ in range(3)]  # world -> camera
    C = rng.normal(size=(3, 3))  # camera centres
    def rel(a, b):
        R = Rs[b].matrix() @ Rs[a].matrix().T
        t = Rs[b].matrix() @ (C[a] - C[b])
        return R, t / np.linalg.norm(t)
    poses = [rel(0, 1), rel(1, 2), rel(0, 2)]
    values = gtsam.Values()
    Rk = [gtsam.symbol("r", p) for p in range(3)]
    tk = [gtsam.symbol("e", p) for p in range(3)]
    for p, (R, t) in enumerate(poses):
        values.insert(Rk[p], gtsam.Rot3(R))
        values.insert(tk[p], gtsam.Unit3(t))
    f = pose_composition_factor(tuple(Rk), tuple(tk), 1e-3, 1e-3)
    assert np.abs(f.unwhitenedError(values)).max() < 1e-12
    # perturb, then compare the factor's Jacobian with differences of its error at another step
    moved = gtsam.Values()
    for p in range(3):
        moved.insert(Rk[p], values.atRot3(Rk[p]).retract(rng.normal(scale=0.05, size=3)))
        moved.insert(tk[p], values.atUnit3(tk[p]).retract(rng.normal(scale=0.05, size=2)))
    A = f.linearize(moved).jacobian()[0] * 1e-3  # undo the whitening (sigma 1e-3)
    col, h = 0, 1e-4
    for p, key in enumerate(Rk + tk):
        d = 3 if p < 3 else 2
        for a in range(d):
            step = np.zeros(d)
            step[a] = h
            up, down = gtsam.Values(moved), gtsam.Values(moved)
            x = moved.atRot3(key) if p < 3 else moved.atUnit3(key)
            up.update(key, x.retract(step))
            down.update(key, x.retract(-step))
            num = (f.unwhitenedError(up) - f.unwhitenedError(down)) / (2 * h)
            np.testing.assert_allclose(A[:, col], num, atol=1e-6)
            col += 1


def test_calibrated_linked_pairs_answer_pose_covariance():
    sq = simulate_sequence(3, 2, sigma=0.5, rng=2)
    out = _graph(sq, 0.5).optimize(links=("homography", "pose"))
    for r in out.pairs.values():
        C = r.covariance_pose()
        assert C.shape == (5, 5) and np.all(np.linalg.eigvalsh(C) > 0)


def test_calibrated_graph_arguments_are_checked():
    sq = simulate_sequence(3, 2, sigma=0.5, rng=0)
    g = fhgraph.ViewGraph(sigma=0.5)
    g.add_pair(0, 1, sq.x[0], sq.x[1], sq.labels)
    with pytest.raises(ValueError, match="'pose' needs known intrinsics"):
        g.optimize(links=("pose",))
    K0 = intrinsics_from_camera(sq.P[0], sq.X)[0]
    gk = fhgraph.ViewGraph(sigma=0.5, K={0: K0, 1: K0})
    with pytest.raises(ValueError, match=r"no intrinsics for view\(s\) \[2\]"):
        gk.add_pair(1, 2, sq.x[1], sq.x[2], sq.labels)
    with pytest.raises(ValueError, match="K: expected"):
        fhgraph.ViewGraph(K=np.eye(2))
    with pytest.raises(ValueError, match=r"K\[3\]"):
        fhgraph.ViewGraph(K={3: np.zeros((3, 3))})


def test_a_pure_rotation_pair_is_refused_with_its_reason():
    from scenes import pure_rotation

    x1, x2, K, _ = pure_rotation(np.random.default_rng(0), 80, 0.3)
    g = fhgraph.ViewGraph(sigma=0.3, K=K)
    g.add_pair(0, 1, x1, x2, -np.ones(80, int))
    with pytest.raises(fhgraph.DegenerateError, match=r"pair \(0, 1\): a pure rotation"):
        g.optimize(links=())
