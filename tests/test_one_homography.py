"""labels=None when one homography holds the matches (a planar scene or a pure rotation) and a few wrong
matches are all that lies off it: an arbitrary F would fit them (F = [e2]x H fits any 2 exactly)."""

import numpy as np
import pytest

import fhgraph
from fhgraph.geometry.essential import rotation_angle_deg
from fhgraph.metrics import transfer_error
from fhgraph.results import Status
from fhgraph.simulate import simulate
from scenes import K_ROTATION, pure_rotation

K = K_ROTATION


def _wrong(x2, n_bad, rng):
    x2 = x2.copy()
    x2[:n_bad] = rng.uniform(0, 512, (n_bad, 2))
    return x2


def _rotation(seed, n=200, n_bad=5, sigma=0.3):
    rng = np.random.default_rng(seed)
    x1, x2, _, R = pure_rotation(rng, n, sigma)
    return x1, _wrong(x2, n_bad, rng), R


@pytest.mark.parametrize("n_bad", [2, 5, 20])
def test_rotation_with_wrong_matches_and_K_is_rotation_only(n_bad):
    """Before: 2-10 wrong matches made every calibrated solution fail (DegenerateError) or, at 20, a
    spurious translation came out as converged."""
    for seed in range(3):
        x1, x2, R = _rotation(seed, n_bad=n_bad)
        r = fhgraph.estimate(x1, x2, None, K=K)
        assert r.status == fhgraph.Status.ROTATION_ONLY and r.t is None and r.F is None
        assert np.all(r.labels[:n_bad] == -2) and np.mean(r.labels[n_bad:] == 0) >= 0.97
        assert rotation_angle_deg(r.R, R) < 0.1


@pytest.mark.parametrize("n_bad", [0, 2, 5, 20])
def test_planar_scene_with_wrong_matches_without_K_is_the_homography_alone(n_bad):
    """Before: with 2-20 wrong matches an F fitted to them came out 'converged' (without them:
    DegenerateError)."""
    for seed in range(3):
        sc = simulate(1, sigma=0.5, points_per_plane=150, off_plane_points=0, rng=seed)
        x2 = _wrong(sc.x2, n_bad, np.random.default_rng(seed))
        r = fhgraph.estimate(sc.x1, x2, None)
        assert r.status == fhgraph.Status.HOMOGRAPHY_ONLY and r.F is None and r.e2 is None
        assert set(r.H) == {0} and np.all(r.labels[:n_bad] == -2) and np.mean(r.labels[n_bad:] == 0) >= 0.97
        assert np.array_equal(r.inliers, r.labels == 0)
        assert transfer_error(r.H[0], sc.x1_true, sc.x2_true) < 0.3  # about sigma / sqrt(points / 4)
        assert r.covariance_H(0).shape == (9, 9)
        with pytest.raises(ValueError, match="no F"):
            r.covariance_F()
        assert "homography_only" in r.summary()


def test_planar_scene_with_wrong_matches_and_K_is_planar_ambiguous():
    sc = simulate(1, sigma=0.5, points_per_plane=150, off_plane_points=0, rng=1)
    x2 = _wrong(sc.x2, 6, np.random.default_rng(1))
    Kc = np.linalg.qr(sc.P1[:, :3][::-1].T)[1].T[::-1, ::-1]  # RQ: P1 = K [R | t]
    Kc = Kc * np.sign(np.diag(Kc))[None, :]
    Kc /= Kc[2, 2]
    r = fhgraph.estimate(sc.x1, x2, None, K=Kc)
    assert r.status == fhgraph.Status.PLANAR_AMBIGUOUS and np.all(r.labels[:6] == -2)


def test_enough_parallax_off_one_plane_still_gives_F():
    """A plane and as many off-plane matches as a plane needs (8), plus wrong matches: F is estimated."""
    for seed in range(3):
        sc = simulate(1, sigma=0.5, points_per_plane=100, off_plane_points=12, rng=seed)
        x2 = _wrong(sc.x2, 5, np.random.default_rng(seed))
        r = fhgraph.estimate(sc.x1, x2, None)
        assert r.F is not None and r.status == fhgraph.Status.CONVERGED


def test_no_planes_on_a_rotation_with_wrong_matches():
    x1, x2, R = _rotation(0, n_bad=5)
    r = fhgraph.estimate(x1, x2, None, planes=False)
    assert r.status == fhgraph.Status.HOMOGRAPHY_ONLY and r.F is None and np.all(r.labels[:5] == -2)
    rk = fhgraph.estimate(x1, x2, None, planes=False, K=K)
    assert rk.status == fhgraph.Status.ROTATION_ONLY and rotation_angle_deg(rk.R, R) < 0.1


def test_photos_of_one_plane_end_to_end(tmp_path, capsys):
    """Two rendered photos of one textured plane: matches -> the homography alone, its picture and its JSON."""
    import json

    import cv2
    from rendering import camera, render_planes, rotation

    from fhgraph.cli import main

    P1 = camera(K, np.eye(3), np.zeros(3))
    P2 = camera(K, rotation(0.02, -0.05, 0.01), np.array([0.6, 0.1, 0.1]))
    sc = render_planes(np.random.default_rng(3), [(np.array([-6.0, -6.0, 9.0]), np.array([12.0, 0.0, 2.0]),
                                                   np.array([0.0, 12.0, 0.0]))], P1, P2)
    m = fhgraph.match(*sc.images)
    r = fhgraph.estimate(m.x1, m.x2, None)
    assert r.status == fhgraph.Status.HOMOGRAPHY_ONLY and r.inliers.sum() >= 0.9 * len(m.x1)
    on = r.labels == 0
    Y = np.column_stack([m.x1[on], np.ones(int(on.sum()))]) @ sc.H[0].T  # the true transfers
    assert transfer_error(r.H[0], m.x1[on], Y[:, :2] / Y[:, 2:]) < 0.2
    pytest.importorskip("matplotlib")
    from matplotlib.figure import Figure

    from fhgraph import plotting

    ax = Figure().add_subplot()
    plotting.plot_matches(r, m.x1, m.x2, *sc.images, ax=ax)
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert texts[0] == f"plane 0 ({int(on.sum())})" and "epipolar lines" not in texts
    assert "no F (homography_only)" in ax.get_title()
    paths = [tmp_path / "a.png", tmp_path / "b.png"]
    for p, img in zip(paths, sc.images):
        cv2.imwrite(str(p), img)
    # --sigma auto: at the default "estimate" the measured noise of rendered textures (0.03 px) splits the one
    # plane into pieces whose homographies then determine an F (issue 16's splits)
    assert main(["images", *map(str, paths), "--sigma", "auto", "--plot", str(tmp_path / "p.png"),
                 "--json", str(tmp_path / "r.json")]) == 0
    doc = json.loads((tmp_path / "r.json").read_text())
    assert doc["F"] is None and doc["status"] == "homography_only" and (tmp_path / "p.png").stat().st_size > 0
    assert "F and e2: none (homography_only" in capsys.readouterr().out


def _with_wrong(sc, n_wrong, seed):
    rng = np.random.default_rng(seed)
    w1 = rng.uniform(sc.x1.min(0), sc.x1.max(0), (n_wrong, 2))
    w2 = rng.uniform(sc.x2.min(0), sc.x2.max(0), (n_wrong, 2))
    return np.vstack([sc.x1, w1]), np.vstack([sc.x2, w2])


def test_planar_scene_with_half_wrong_matches_is_the_homography_alone():
    """150 wrong matches among 300: an F fitted to them gathers chance support beyond 8 matches, but not
    beyond chance (the a-contrario test)."""
    for seed in range(5):
        sc = simulate(1, sigma=0.5, points_per_plane=150, off_plane_points=0, rng=seed)
        x1, x2 = _with_wrong(sc, 150, seed)
        r = fhgraph.estimate(x1, x2, None)
        assert r.status == fhgraph.Status.HOMOGRAPHY_ONLY and np.all(r.labels[150:] == -2)


def test_one_plane_with_real_parallax_among_many_wrong_matches_keeps_F():
    for seed in range(5):
        sc = simulate(1, sigma=0.5, points_per_plane=100, off_plane_points=30, rng=seed)
        x1, x2 = _with_wrong(sc, 100, seed)
        r = fhgraph.estimate(x1, x2, None)
        assert r.F is not None and r.status == fhgraph.Status.CONVERGED


def test_parallax_test_on_real_parallax_and_on_wrong_matches():
    from fhgraph.detection import inlier_thresholds
    from fhgraph.detection.parallax import parallax_log10_nfa

    t_F, _ = inlier_thresholds(0.5, 0.99)
    chance = []
    for seed in range(40):
        sc = simulate(1, sigma=0.5, points_per_plane=60, off_plane_points=15, rng=seed)
        off = sc.labels < 0
        nfa, inl = parallax_log10_nfa(sc.H[0], sc.x1[off], sc.x2[off], t_F, np.random.default_rng(0))
        assert nfa <= 0 and inl.sum() >= 12  # most off-plane points on one epipole, significant at max_nfa = 1
        x1, x2 = _with_wrong(sc, 60, seed)
        wrong = slice(len(sc.x1), None)
        chance.append(parallax_log10_nfa(sc.H[0], x1[wrong], x2[wrong], t_F, np.random.default_rng(0))[0])
    assert np.mean(np.array(chance) > 0) >= 0.9  # wrong matches alone: no parallax


def test_a_rotation_whose_parallax_the_reassignment_removes_is_one_homography():
    # a pure rotation among wrong matches: the planar test saw parallax (wrong matches on the lines of
    # one epipole), the re-assignment then left 1 match off the plane; this raised DegenerateError
    g = np.random.default_rng(11)
    for _ in range(94):
        s, n, nw = float(g.choice([0.2, 0.5, 1.0])), int(g.integers(60, 200)), int(g.integers(10, 80))
        x1, x2, _, _ = pure_rotation(g, n, s)
        x1 = np.vstack([x1, g.uniform(x1.min(0), x1.max(0), (nw, 2))])
        x2 = np.vstack([x2, g.uniform(x2.min(0), x2.max(0), (nw, 2))])
    r = fhgraph.estimate(x1, x2, None, rng=0)
    assert r.status == Status.HOMOGRAPHY_ONLY and r.F is None
    assert r.inliers[:n].all() and not r.inliers[n:].any()


def test_wrong_matches_on_the_lines_of_one_epipole_do_not_make_a_rotation_3d(monkeypatch):
    # 50 wrong matches among 200 of a pure rotation: 9 of them fall within the 1 px epipolar bound of one
    # F = [e2]x H, an NFA of 0.19; significant at the plane search's bound (1), not at the planar test's (0.1)
    import fhgraph.api

    g = np.random.default_rng(11)
    for _ in range(5):
        x1, x2, _, _ = pure_rotation(g, 150, 0.5)
        x1 = np.vstack([x1, g.uniform(x1.min(0), x1.max(0), (50, 2))])
        x2 = np.vstack([x2, g.uniform(x2.min(0), x2.max(0), (50, 2))])
    r = fhgraph.estimate(x1, x2, None, rng=0)
    assert r.status == Status.HOMOGRAPHY_ONLY and r.inliers[:150].all() and not r.inliers[150:].any()
    monkeypatch.setattr(fhgraph.api, "PARALLAX_NFA_SHARE", 1.0)
    assert fhgraph.estimate(x1, x2, None, rng=0).F is not None


def test_parallax_test_sampson_errors_are_those_of_f_from_its_epipole():
    """The parallax test scores each sampled epipole e by the Sampson errors (14) of F = [e]x H, from
    coefficients linear in e: they equal fhgraph.geometry.sampson_F of that F, for epipoles finite and
    at infinity."""
    from fhgraph.detection.parallax import _coefficients, _sampson
    from fhgraph.geometry import sampson_F

    rng = np.random.default_rng(3)
    x1, x2 = rng.uniform(0, 640, (50, 2)), rng.uniform(0, 480, (50, 2))
    H = np.array([[1.1, 0.05, 12.0], [-0.03, 0.97, -7.0], [2e-4, -1e-4, 1.0]])
    E = np.vstack([rng.normal(size=(6, 3)) * [300.0, 300.0, 1.0], [[1.0, 0.3, 0.0]]])
    X1, X2 = np.column_stack([x1, np.ones(50)]), np.column_stack([x2, np.ones(50)])
    S = _sampson(E, _coefficients(H, X1 @ H.T, X2))
    for e, s in zip(E, S):
        ex = np.array([[0.0, -e[2], e[1]], [e[2], 0.0, -e[0]], [-e[1], e[0], 0.0]])
        ref = sampson_F(ex @ H, x1, x2)
        np.testing.assert_allclose(s, ref, rtol=1e-9, atol=1e-12 * ref.max())


def test_parallax_test_on_many_matches_ranks_on_a_subsample_and_scores_on_all(monkeypatch):
    """Above SCORE_MATCHES matches the epipole hypotheses are ranked on a stratified subsample and the
    best one is scored on every match: the same decision and nearly the same inliers as ranking on all."""
    from fhgraph.detection import inlier_thresholds, parallax
    from fhgraph.detection.parallax import parallax_log10_nfa

    sc = simulate(1, sigma=0.5, points_per_plane=100, off_plane_points=6000, rng=2)
    off = sc.labels < 0
    t_F, _ = inlier_thresholds(0.5, 0.99)
    nfa, inl = parallax_log10_nfa(sc.H[0], sc.x1[off], sc.x2[off], t_F, np.random.default_rng(0))
    monkeypatch.setattr(parallax, "SCORE_MATCHES", 10**6)
    nfa_all, inl_all = parallax_log10_nfa(sc.H[0], sc.x1[off], sc.x2[off], t_F, np.random.default_rng(0))
    assert nfa <= 0 and nfa_all <= 0
    assert inl.mean() > 0.95 and np.mean(inl == inl_all) > 0.99
