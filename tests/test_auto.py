import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

import fhgraph
from fhgraph.metrics import epipolar_error
from fhgraph.simulate import simulate


def misclassification(pred, truth):
    """The field's score: best one-to-one matching of planes; no plane and outliers are class 0."""
    t, p = np.where(truth < 0, 0, truth + 1), np.where(pred < 0, 0, pred + 1)
    tc, pc = np.unique(t), np.unique(p)
    M = np.array([[np.sum((t == a) & (p == b)) for b in pc] for a in tc])
    correct = M[0, 0] if tc[0] == 0 and pc[0] == 0 else 0
    if len(tc) > 1 and len(pc) > 1:
        r, c = linear_sum_assignment(-M[1:, 1:])
        correct += M[1 + r, 1 + c].sum()
    return 1 - correct / len(t)


def contaminated(seed, outliers=0.3):
    sc = simulate(3, sigma=1.0, points_per_plane=60, off_plane_points=60, rng=seed)
    rng = np.random.default_rng(seed)
    no = int(outliers * len(sc.x1))
    x1 = np.vstack([sc.x1, rng.uniform(-256, 256, (no, 2))])
    x2 = np.vstack([sc.x2, rng.uniform(-256, 256, (no, 2))])
    return sc, x1, x2, np.r_[sc.labels, np.full(no, -1)], np.r_[np.ones(len(sc.x1), bool), np.zeros(no, bool)]


def test_labels_none_finds_planes_and_outliers():
    errs, ratios = [], []
    for seed in range(4):
        sc, x1, x2, truth, good = contaminated(seed)
        r = fhgraph.estimate(x1, x2, None, sigma=1.0)
        assert r.labels.shape == (len(x1),) and r.inliers.shape == (len(x1),)
        assert (~r.inliers[~good]).mean() > 0.9  # outliers found
        assert (~r.inliers[good]).mean() < 0.05  # few good matches lost
        assert np.all(r.labels[~r.inliers] == -2)  # outliers are -2, matches on no plane -1
        errs.append(misclassification(r.labels, truth))
        oracle = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
        ratios.append(epipolar_error(r.F, sc.x1_true, sc.x2_true) / epipolar_error(oracle.F, sc.x1_true, sc.x2_true))
        assert np.isfinite(r.residuals).all()
    assert np.mean(errs) < 0.15
    assert np.mean(ratios) < 1.25


def test_gric_assignment_option_and_bad_options():
    _, x1, x2, _, _ = contaminated(1)
    a = fhgraph.estimate(x1, x2, None, sigma=1.0, detection={"assignment": "gric"})
    b = fhgraph.estimate(x1, x2, None, sigma=1.0)
    assert (a.labels >= 0).sum() < (b.labels >= 0).sum()  # GRIC leaves more points off the planes
    with pytest.raises(ValueError, match="assignment: expected one of 'energy', 'chi2', 'gric'"):
        fhgraph.estimate(x1, x2, None, detection={"assignment": "mdl"})


def test_labels_none_rng_seeds_the_detection():
    _, x1, x2, _, _ = contaminated(2)
    a = fhgraph.estimate(x1, x2, None, sigma=1.0, rng=7)
    b = fhgraph.estimate(x1, x2, None, sigma=1.0, rng=np.random.default_rng(7))
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_array_equal(a.F, b.F)
    c = fhgraph.estimate(x1, x2, None, sigma=1.0)
    d = fhgraph.estimate(x1, x2, None, sigma=1.0, rng=0)  # the default is seed 0
    np.testing.assert_array_equal(c.labels, d.labels)
    with pytest.raises(TypeError, match="rng"):
        fhgraph.estimate(x1, x2, None, rng="seed")
    with pytest.raises(ValueError, match="rng: only used with labels=None"):
        fhgraph.estimate(x1, x2, np.full(len(x1), -1), rng=1)


def test_labels_none_with_too_few_matches():
    sc = simulate(0, sigma=1.0, off_plane_points=7, rng=2)
    with pytest.raises(fhgraph.DegenerateError, match="automatic estimation needs at least 8"):
        fhgraph.estimate(sc.x1, sc.x2, None)


def test_labels_none_on_a_scene_without_planes():
    sc = simulate(0, sigma=1.0, off_plane_points=80, rng=3)
    r = fhgraph.estimate(sc.x1, sc.x2, None, sigma=1.0)
    assert r.H == {} or sum((r.labels >= 0)) < 0.2 * len(sc.x1)
    assert epipolar_error(r.F, sc.x1_true, sc.x2_true) < 1.0


@pytest.mark.parametrize("sigma", [0.2, 1.0, 2.5])
def test_robust_sigma_measures_the_noise_of_contaminated_matches(sigma):
    """sigma='estimate' with labels=None: the noise level of matches with 25% wrong ones, from the
    matches alone, within 25% of the truth (3 planes and points off them, every seed)."""
    from fhgraph.front_end import robust_sigma

    for seed in range(3):
        sc = simulate(3, sigma=sigma, points_per_plane=60, off_plane_points=60, rng=100 + seed)
        rng = np.random.default_rng(seed)
        x1, x2 = sc.x1.copy(), sc.x2.copy()
        bad = rng.choice(len(x1), len(x1) // 4, replace=False)
        x2[bad] = rng.uniform(-256, 256, (len(bad), 2))
        assert robust_sigma(x1, x2) == pytest.approx(sigma, rel=0.25)


def test_labels_none_with_estimated_sigma_matches_the_true_sigma():
    sc0 = simulate(3, sigma=0.3, points_per_plane=60, off_plane_points=60, rng=5)
    rng = np.random.default_rng(5)
    no = len(sc0.x1) // 3
    x1 = np.vstack([sc0.x1, rng.uniform(-256, 256, (no, 2))])
    x2 = np.vstack([sc0.x2, rng.uniform(-256, 256, (no, 2))])
    truth = np.r_[sc0.labels, np.full(no, -1)]
    auto = fhgraph.estimate(x1, x2, None, sigma="estimate")
    known = fhgraph.estimate(x1, x2, None, sigma=0.3)
    assert auto.sigma == pytest.approx(0.3, rel=0.25)
    assert misclassification(auto.labels, truth) <= misclassification(known.labels, truth) + 0.03
    # a sigma 3x too large merges what the estimated one keeps apart, or at least is no better
    loose = fhgraph.estimate(x1, x2, None, sigma=1.0)
    assert misclassification(auto.labels, truth) <= misclassification(loose.labels, truth) + 0.03
    e_auto = epipolar_error(auto.F, sc0.x1_true, sc0.x2_true)
    e_known = epipolar_error(known.F, sc0.x1_true, sc0.x2_true)
    assert e_auto < 1.2 * e_known


def test_estimated_sigma_needs_enough_matches_and_an_epipolar_geometry():
    rng = np.random.default_rng(0)
    x1, x2 = rng.uniform(0, 500, (7, 2)), rng.uniform(0, 500, (7, 2))
    with pytest.raises(fhgraph.DegenerateError, match="7 matches; sigma='estimate' needs at least 8"):
        fhgraph.estimate(x1, x2, None, sigma="estimate")
    sc = simulate(1, sigma=0.5, points_per_plane=40, off_plane_points=0, rng=3)  # one plane: no epipole
    from fhgraph.front_end import robust_sigma

    # from the plane's homography: a robust F fitted to a planar scene would give about 0.28 px
    assert robust_sigma(sc.x1, sc.x2) == pytest.approx(0.5, rel=0.2)
    r = fhgraph.estimate(sc.x1, sc.x2, None, sigma="estimate")  # one homography: F is not determined
    assert r.status == fhgraph.Status.HOMOGRAPHY_ONLY and r.F is None and np.all(r.labels == 0)


@pytest.mark.parametrize("seed", [2, 16])
def test_chance_planes_of_points_off_the_planes_are_dissolved(seed):
    """Three planes and as many matches off them (benchmarks/bench_planes.py, N = 500): planes made of
    matches off the planes plus the part of a real plane where its homography crosses theirs passed the
    a-contrario test on all their matches (9 and 6 planes found); tested also on the matches that no
    larger plane explains, the three true planes are found and nothing else."""
    sc = simulate(3, points_per_plane=125, off_plane_points=125, rng=seed)
    r = fhgraph.estimate(sc.x1, sc.x2, None)
    assert len(r.H) == 3
    for g in range(3):  # each true plane recovered, as bench_planes counts it: one found plane holds at
        # least half of it and draws at least half of its own matches from it (planes also take the
        # matches off the planes that fall within their tolerance)
        on_g = sc.labels == g
        k = max(r.H, key=lambda k: np.sum(on_g & (r.labels == k)))
        both = np.sum(on_g & (r.labels == k))
        assert both >= 0.5 * on_g.sum() and both >= 0.5 * np.sum(r.labels == k)
