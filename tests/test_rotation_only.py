"""Calibrated estimates of a pure rotation (Status.ROTATION_ONLY): every query answers or says why."""

import numpy as np
import pytest

import fhgraph
from fhgraph.geometry.essential import rotation_angle_deg
from scenes import pure_rotation


@pytest.fixture(scope="module")
def rotation():
    return pure_rotation(np.random.default_rng(0), 60, 0.3)


def test_rotation_only_result_answers_every_query(rotation):
    x1, x2, K, R = rotation
    r = fhgraph.estimate(x1, x2, -np.ones(60, int), K=K, sigma=0.3)
    assert r.status == fhgraph.Status.ROTATION_ONLY and r.F is None and r.t is None
    assert "F and e2: none (rotation_only" in r.summary() and repr(r) == r.summary(covariance=False)
    for query in (r.covariance_F, r.covariance_e2):
        with pytest.raises(ValueError, match="this estimate has no F"):
            query()
    assert r.covariance_pose().shape == (3, 3)
    cos = (np.trace(r.R.T @ R) - 1) / 2
    assert np.degrees(np.arccos(min(1.0, cos))) < 0.2


def test_rotation_only_with_outlier_labels_keeps_them_out(rotation):
    x1, x2, K, _ = rotation
    labels = -np.ones(60, int)
    labels[:3] = -2
    x2 = x2.copy()
    x2[:3] += 40.0
    r = fhgraph.estimate(x1, x2, labels, K=K, sigma=0.3)
    assert r.status == fhgraph.Status.ROTATION_ONLY
    np.testing.assert_array_equal(r.labels, labels)
    assert not r.inliers[:3].any() and r.inliers[3:].all()
    assert np.all(r.residuals[:3] > 10) and np.median(r.residuals[3:]) < 1.0


@pytest.mark.parametrize("seed", [0, 1, 27])
def test_a_translating_scene_with_gross_errors_is_not_called_a_rotation(seed):
    """Labels holding many gross errors (25 of 90 matches moved by up to 40 px) make both the calibrated and the
    rotation-only least-squares fits bad; a rotation that explains under half of the matches at the noise must
    not win by GRIC (it did, with a rotation 13-28 degrees off)."""
    from fhgraph.geometry import essential as ess
    from fhgraph.simulate import simulate

    sc = simulate(2, sigma=0.2, points_per_plane=40, off_plane_points=10, rng=seed)
    K1, _, _ = ess.intrinsics_from_camera(sc.P1)
    K2, _, _ = ess.intrinsics_from_camera(sc.P2)
    rng = np.random.default_rng(seed)
    x2 = sc.x2.copy()
    k = rng.choice(len(x2), 25, replace=False)
    x2[k] += rng.uniform(-40, 40, (25, 2))
    with pytest.warns(fhgraph.GrossOutlierWarning):
        r = fhgraph.estimate(sc.x1, x2, sc.labels, K1=K1, K2=K2, sigma=0.2)
    assert r.status != fhgraph.Status.ROTATION_ONLY and r.t is not None


def test_a_rotation_among_wrong_matches_from_raw_matches_with_K():
    """labels=None with K: a pure rotation, 150 matches and 50 wrong ones. The detection's labels hold some of the
    wrong matches, so no calibrated solution is valid and the rotation's least-squares fit is pulled by them; it
    still explains more than half of the matches at the noise, and wins (it raised DegenerateError: the test was
    the sum of all its residuals against chi-square); then it is refitted on the matches of its infinite
    homography (the fit on the labelled inliers was 0.29 degrees off)."""
    from fhgraph.geometry import essential as ess

    rng = np.random.default_rng(0)
    x1, x2, K, R = pure_rotation(rng, 150, 0.5)
    x1 = np.vstack([x1, rng.uniform(x1.min(0), x1.max(0), (50, 2))])
    x2 = np.vstack([x2, rng.uniform(x2.min(0), x2.max(0), (50, 2))])
    r = fhgraph.estimate(x1, x2, None, K=K)
    assert r.status == fhgraph.Status.ROTATION_ONLY and r.t is None
    assert ess.rotation_angle_deg(r.R, R) < 0.1
    assert r.inliers[:150].sum() >= 145 and r.inliers[150:].sum() <= 2


def test_translating_scenes_with_wrong_matches_are_not_called_rotations():
    """40 random simulated scenes (1-3 planes, noise 0-2 px, general or sideways motion, every one translating)
    with up to 39 wrong matches, K given, labels (the wrong ones on no plane) or labels=None: a rotation that does
    not fit half of the matches at the noise must not win (before: 27% of such scenes were called rotations)."""
    import warnings

    from fhgraph.geometry import essential as ess
    from fhgraph.simulate import simulate

    rng = np.random.default_rng(11)
    called = 0
    for _ in range(40):
        sigma = float(rng.choice([0.0, 0.2, 0.5, 1.0, 2.0]))
        sc = simulate(int(rng.integers(1, 4)), sigma=sigma, points_per_plane=int(rng.integers(4, 40)),
                      off_plane_points=int(rng.integers(0, 30)), motion=str(rng.choice(["general", "sideways"])),
                      rng=int(rng.integers(1_000_000)))
        K1, K2 = ess.intrinsics_from_camera(sc.P1)[0], ess.intrinsics_from_camera(sc.P2)[0]
        nw = int(rng.integers(0, 40))
        x1 = np.vstack([sc.x1, rng.uniform(sc.x1.min(0), sc.x1.max(0), (nw, 2))])
        x2 = np.vstack([sc.x2, rng.uniform(sc.x2.min(0), sc.x2.max(0), (nw, 2))])
        labels = np.concatenate([sc.labels, np.full(nw, -1)]) if rng.random() < 0.5 else None
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", fhgraph.GrossOutlierWarning)
                r = fhgraph.estimate(x1, x2, labels, K1=K1, K2=K2)
        except fhgraph.DegenerateError:
            continue
        called += r.status == fhgraph.Status.ROTATION_ONLY
    assert called <= 1


def test_a_rotation_with_few_matches_within_the_noise_bound_keeps_the_search_estimate():
    # 10 matches of a pure rotation at 0.01 px and 8 wrong ones: 3 matches lie within the epipolar bound
    # of the measured noise, too few to refine on; this raised the labelled path's ValueError
    rng = np.random.default_rng(5)
    for _ in range(359):  # the 359th scene of a random sweep (10-120 matches, 0-40 wrong)
        n = int(rng.integers(10, 120))
        sigma, nw = float(rng.choice([0.01, 0.2, 0.5, 1.0, 2.0])), int(rng.integers(0, 40))
        x1, x2, K, R = pure_rotation(rng, n, sigma)
        if nw:
            x1 = np.vstack([x1, rng.uniform(x1.min(0), x1.max(0), (nw, 2))])
            x2 = np.vstack([x2, rng.uniform(x2.min(0), x2.max(0), (nw, 2))])
    assert (n, sigma, nw) == (10, 0.01, 8)
    r = fhgraph.estimate(x1, x2, None, K=K)
    assert rotation_angle_deg(r.R, R) < 0.1
