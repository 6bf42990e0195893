"""Raw matches (labels=None): the -2 outlier label and its round trip, planes=False, gross-outlier
warnings, sigma="auto", the bounds on what OpenCV and the plane search are given."""

import subprocess
import sys
import warnings

import cv2
import numpy as np
import pytest

import fhgraph
from fhgraph.api import GrossOutlierWarning
from fhgraph.detection import (OUTLIER, PlaneDetectionOptions, plane_cores, plane_tolerances, robust_F, robust_sigma,
                               stratified_subsample)
from fhgraph.geometry import sampson_F
from fhgraph.metrics import epipolar_error
from fhgraph.simulate import simulate


def contaminated(seed, wrong=0.3, sigma=1.0):
    sc = simulate(3, sigma=sigma, points_per_plane=50, off_plane_points=50, rng=seed)
    rng = np.random.default_rng(seed)
    no = int(wrong / (1 - wrong) * len(sc.x1))
    x1 = np.vstack([sc.x1, rng.uniform(-256, 256, (no, 2))])
    x2 = np.vstack([sc.x2, rng.uniform(-256, 256, (no, 2))])
    return sc, x1, x2, np.r_[np.ones(len(sc.x1), bool), np.zeros(no, bool)]


def test_outliers_are_minus_two_and_the_round_trip_excludes_them():
    sc, x1, x2, good = contaminated(0)
    r = fhgraph.estimate(x1, x2, None)
    assert set(np.unique(r.labels)) <= {-2, -1} | set(r.H)
    np.testing.assert_array_equal(r.labels == OUTLIER, ~r.inliers)
    assert (r.labels[~good] == OUTLIER).mean() > 0.9
    with warnings.catch_warnings():
        warnings.simplefilter("error", GrossOutlierWarning)
        back = fhgraph.estimate(x1, x2, r.labels)  # -2 excluded: no gross outliers left
    keep = r.labels != OUTLIER
    alone = fhgraph.estimate(x1[keep], x2[keep], r.labels[keep])
    np.testing.assert_allclose(back.F, alone.F, atol=1e-12)
    np.testing.assert_array_equal(back.inliers, keep)
    np.testing.assert_array_equal(back.labels, r.labels)
    assert back.residuals.shape == (len(x1),)
    # the old convention (outliers as -1) keeps the wrong matches in the estimate: it is flagged
    with pytest.warns(GrossOutlierWarning, match="gross outliers"):
        fhgraph.estimate(x1, x2, np.where(r.labels == OUTLIER, -1, r.labels))


def test_verify_labels_and_check_keep_minus_two():
    sc = simulate(2, points_per_plane=30, off_plane_points=10, rng=1)
    labels = sc.labels.copy()
    labels[:3] = -2
    out, _ = fhgraph.verify_labels(sc.x1, sc.x2, labels)
    assert np.all(out[:3] == -2)
    with pytest.raises(ValueError, match=r"labels: expected -1 \(no plane\), -2 \(outlier\)"):
        fhgraph.estimate(sc.x1, sc.x2, np.full(len(sc.x1), -3))
    # every match an outlier: said so (it was "0 point(s) on no plane; F needs at least 8")
    with pytest.raises(ValueError, match=r"labels: all 70 matches are labelled -2 \(outliers, excluded\)"):
        fhgraph.estimate(sc.x1, sc.x2, np.full(len(sc.x1), -2))


def test_viewgraph_rejects_outlier_labels():
    sc = simulate(1, points_per_plane=30, off_plane_points=10, rng=2)
    g = fhgraph.ViewGraph()
    with pytest.raises(ValueError, match="labels: -2 \\(outlier\\) is not accepted by add_pair"):
        g.add_pair(0, 1, sc.x1, sc.x2, np.where(np.arange(len(sc.x1)) < 2, -2, sc.labels))


@pytest.mark.parametrize("wrong", [0.3, 0.5, 0.7])
def test_planes_false_is_a_robust_F_at_least_as_accurate_as_magsac(wrong):
    ours, magsac = [], []
    for seed in range(4):
        sc, x1, x2, good = contaminated(seed, wrong)
        r = fhgraph.estimate(x1, x2, None, planes=False)
        assert r.H == {} and np.all(r.labels[r.inliers] == -1)
        assert (~r.inliers[~good]).mean() > 0.9  # wrong matches rejected
        F, _ = cv2.findFundamentalMat(x1, x2, cv2.USAC_MAGSAC, 2.576, 0.999, 10000)
        ours.append(epipolar_error(r.F, sc.x1_true, sc.x2_true))
        magsac.append(epipolar_error(F, sc.x1_true, sc.x2_true))
    assert np.median(ours) <= np.median(magsac)


def test_planes_must_be_a_bool():
    sc = simulate(1, points_per_plane=30, off_plane_points=10, rng=2)
    with pytest.raises(TypeError, match="planes: expected True or False"):
        fhgraph.estimate(sc.x1, sc.x2, None, planes="no")


def test_sigma_auto_is_one_pixel_with_labels_and_measured_without():
    sc = simulate(2, sigma=0.4, points_per_plane=80, off_plane_points=80, rng=5)
    assert fhgraph.estimate(sc.x1, sc.x2, sc.labels).sigma == 1.0
    r = fhgraph.estimate(sc.x1, sc.x2, None)
    assert r.sigma == pytest.approx(0.4, rel=0.25)


def test_plane_tolerance_measures_relief():
    """tau_k = 0 within the noise for a flat plane; the excess scatter for a plane with relief."""
    sc = simulate(2, sigma=0.0, points_per_plane=4000, off_plane_points=0, rng=3)
    rng = np.random.default_rng(0)
    sigma, relief = 0.5, 1.5
    x1 = sc.x1 + rng.normal(0, sigma, sc.x1.shape)
    x2 = sc.x2 + rng.normal(0, sigma, sc.x2.shape)
    on = sc.labels == 1  # scatter about the plane, as much as relief tau adds, in both views
    x1[on] += rng.normal(0, relief, (on.sum(), 2))
    x2[on] += rng.normal(0, relief, (on.sum(), 2))
    tau = plane_tolerances(sc.H, x1, x2, sc.labels, sigma)
    assert tau[0] < 0.3 * sigma  # sqrt of a median of 2000 chi-square draws: about 0.2 sigma by chance
    assert tau[1] == pytest.approx(relief, rel=0.1)


def test_plane_core_drops_the_points_off_the_plane_that_its_tolerance_took_in():
    """Points off plane 0 with 1.5-10 px of parallax (at 1 px, chi2_2 at 99% takes up to 3 px),
    labelled on it: the core at the noise (0.2 px) leaves them out and keeps the plane's own points."""
    sc = simulate(2, sigma=0.2, points_per_plane=60, off_plane_points=80, rng=4)
    labels = sc.labels.copy()
    H0 = sc.H[0]
    p = np.column_stack([sc.x1_true, np.ones(len(sc.x1))]) @ H0.T
    parallax = np.linalg.norm(p[:, :2] / p[:, 2:] - sc.x2_true, axis=1)
    taken = (sc.labels == -1) & (parallax > 1.5) & (parallax < 10.0)
    assert taken.sum() >= 8  # the scene has such points
    labels[taken] = 0
    labels[:2] = OUTLIER  # other labels pass through
    out = plane_cores(sc.F, sc.x1, sc.x2, labels, sigma=0.2, rng=0)
    assert np.all(out[taken] == -1)
    for k in (0, 1):  # each plane keeps its own points (those beyond the 99% bound of the noise excepted)
        own = (sc.labels == k) & (labels == k)
        assert (out[own] == k).mean() >= 0.95
    keep = labels < 0
    np.testing.assert_array_equal(out[keep], labels[keep])  # no plane, outliers: as they were
    # a "plane" of 3 matches has no core: kept as it is
    few = np.full(len(labels), -1)
    few[np.flatnonzero(sc.labels == 1)[:3]] = 5
    np.testing.assert_array_equal(plane_cores(sc.F, sc.x1, sc.x2, few, sigma=0.2, rng=0), few)
    with pytest.raises(ValueError, match=r"labels: expected shape \(200,\)"):
        plane_cores(sc.F, sc.x1, sc.x2, labels[:-1], sigma=0.2)
    with pytest.raises(ValueError, match="sigma"):
        plane_cores(sc.F, sc.x1, sc.x2, labels, sigma=float("nan"))
    with pytest.raises(ValueError, match="F"):
        plane_cores(np.eye(2), sc.x1, sc.x2, labels, sigma=0.2)


def test_robust_sigma_returns_the_noise_level_F_on_request():
    sc, x1, x2, good = contaminated(3, sigma=0.5)
    s = robust_sigma(x1, x2)
    s2, F = robust_sigma(x1, x2, return_F=True)
    assert s2 == s
    assert np.median(np.sqrt(sampson_F(F, sc.x1, sc.x2))) < 0.5  # the true matches: near their epipolar lines
    assert np.median(np.sqrt(sampson_F(F, x1[~good], x2[~good]))) > 5.0  # the wrong ones: not


def test_auto_F_is_not_pulled_by_planes_with_relief_above_the_noise():
    """Noise 0.2 px, planes with 0.6 px of relief: found at 1 px, the planes hold matches whose
    parallax off them is measurable; the last refinement takes each plane by its flat core at the
    noise, so F is near the F refined alone on the correct matches, without the wrong ones (an
    oracle: median error ratio 1.18 on these seeds; 1.79 before the flat cores)."""
    auto, alone = [], []
    for seed in range(6):
        sc = simulate(3, sigma=0.2, points_per_plane=60, off_plane_points=60, relief=0.6, rng=seed)
        rng = np.random.default_rng(seed)
        x1 = np.vstack([sc.x1, rng.uniform(-256, 256, (60, 2))])
        x2 = np.vstack([sc.x2, rng.uniform(-256, 256, (60, 2))])
        r = fhgraph.estimate(x1, x2, None, rng=0)
        assert len(r.H) >= 2 and set(np.unique(r.labels)) <= {-2, -1} | set(r.H)
        auto.append(epipolar_error(r.F, sc.x1_true, sc.x2_true))
        ref = fhgraph.estimate(sc.x1, sc.x2, np.full(len(sc.x1), -1), sigma=0.2)  # no wrong matches, no planes
        alone.append(epipolar_error(ref.F, sc.x1_true, sc.x2_true))
    assert np.median(auto) <= 1.3 * np.median(alone)
    assert r.robust_cost > 0  # refined with the Cauchy loss at 2 sigma (NOISE_CAUCHY), as planes=False
    assert fhgraph.estimate(x1, x2, None, sigma=0.2, rng=0).robust_cost == 0  # a given sigma: no last step


def test_stratified_subsample_keeps_the_share_of_each_region():
    gen = np.random.default_rng(0)
    x = np.r_[gen.uniform(0, 10, (9000, 2)), gen.uniform(90, 100, (1000, 2))]
    idx = stratified_subsample(x, 500, gen)
    assert len(np.unique(idx)) == 500 and np.all(np.diff(idx) > 0)
    assert 45 <= np.sum(x[idx, 0] > 50) <= 55  # the sparse corner keeps its share of the points (10%)
    # spread: every cell of the dense corner (about 11 points per sampled point) gives some
    cells = np.unique((x[idx][x[idx, 0] < 50] // (10 / 8)).astype(int), axis=0)
    assert len(cells) == 64
    np.testing.assert_array_equal(stratified_subsample(x[:100], 500, gen), np.arange(100))
    again = stratified_subsample(x, 500, np.random.default_rng(5))
    np.testing.assert_array_equal(again, stratified_subsample(x, 500, np.random.default_rng(5)))


def test_plane_search_subsample_keeps_the_mix_of_matches():
    """Matches on no plane spread over the whole image, the planes' matches are denser: a subsample
    by area (the same number per cell) gave the points on no plane 75% of it for 25% of the matches,
    and the plane search split planes and made up new ones from them."""
    sc = simulate(3, points_per_plane=3000, off_plane_points=3000, rng=0)
    idx = stratified_subsample(sc.x1, 2500, np.random.default_rng(0))
    share = np.bincount(sc.labels[idx] + 1, minlength=4) / len(idx)
    np.testing.assert_allclose(share, 0.25, atol=0.02)


def test_opencv_sees_at_most_F_max_matches(monkeypatch):
    sc = simulate(2, points_per_plane=3000, off_plane_points=3000, rng=4)
    sizes = []
    real = cv2.findFundamentalMat

    def spy(a, b, *args):
        sizes.append(len(a))
        return real(a, b, *args)

    monkeypatch.setattr(cv2, "findFundamentalMat", spy)
    F = robust_F(sc.x1, sc.x2, 6.63, 0.999, PlaneDetectionOptions(F_max_matches=2000))
    assert sizes == [2000]
    assert epipolar_error(F, sc.x1_true, sc.x2_true) < 0.5  # all matches scored


def test_fifty_thousand_matches_do_not_take_the_process_down():
    """Issue 14: OpenCV's USAC threw bad_alloc at 50,000 matches and segfaulted at 70,000 (here 70,000;
    about 6 s; benchmarks/bench_raw.py goes to 10^5)."""
    code = ("import fhgraph; from fhgraph.simulate import simulate\n"
            "sc = simulate(3, points_per_plane=17000, off_plane_points=19000, rng=0)\n"
            "r = fhgraph.estimate(sc.x1, sc.x2, None)\n"
            "print(len(r.H), fhgraph.metrics.epipolar_error(r.F, sc.x1_true, sc.x2_true))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    planes, err = out.stdout.split()
    # the subsample keeps the matches' mix (by area, the points on no plane crowded it: F error 0.043 px)
    assert int(planes) == 3 and float(err) < 0.03


def _leverage_draw(draw=37, wrong=50):
    """Draw ``draw`` of benchmarks/bench_raw_covariance.py: 3 planes of 60 points, 60 on no plane, 1 px
    noise, ``wrong`` wrong matches appended (indices 240 on). In draw 37 one wrong match lies beyond the
    other matches of view 2, 10.3 px off its true epipolar line."""
    sc = simulate(3, sigma=0.0, points_per_plane=60, off_plane_points=60, rng=5)
    gen = np.random.default_rng(1)
    for _ in range(draw + 1):
        x1 = np.vstack([sc.x1 + gen.normal(0, 1.0, sc.x1.shape), gen.uniform(-256, 256, (wrong, 2))])
        x2 = np.vstack([sc.x2 + gen.normal(0, 1.0, sc.x2.shape), gen.uniform(-256, 256, (wrong, 2))])
    return sc, x1, x2


@pytest.mark.parametrize("case", ["planes", "no planes", "K"])
def test_a_wrong_match_that_pulls_F_onto_itself_fails_the_leave_one_out_test(case, monkeypatch):
    import fhgraph.api

    sc, x1, x2 = _leverage_draw()
    kw = {"planes": case != "no planes"}
    if case == "K":  # the calibrated model from raw matches (the same wrong match: rotation 0.87 deg off with it)
        kw.update(K1=cv2.decomposeProjectionMatrix(sc.P1)[0], K2=cv2.decomposeProjectionMatrix(sc.P2)[0])
    n = len(sc.x1)
    far = n + np.flatnonzero(sampson_F(sc.F, x1[n:], x2[n:]) > 25.0)  # wrong matches > 5 sigma off F
    e = np.linalg.svd(sc.F)[0][:, 2]
    e_true = e[:2] / e[2]

    def run():
        r = fhgraph.estimate(x1, x2, None, rng=37, **kw)
        d = r.e2[:2] / r.e2[2] - e_true
        return r, float(d @ np.linalg.solve(r.covariance_e2(), d))

    r, nees = run()
    assert not r.inliers[far].any()
    assert nees < 9.21  # chi2_2 at 99%
    monkeypatch.setattr(fhgraph.api, "DELETION_ROUNDS", 0)  # without the test: the wrong match stays, F follows it
    r0, nees0 = run()
    assert r0.inliers[far].any() and nees0 > 9.21


@pytest.mark.parametrize("seed", [2, 4, 56])
def test_eight_matches_among_sixty_wrong_with_K_give_a_result_or_a_degenerate_error(seed):
    # 8 correct matches (no plane) among 59 wrong ones, with intrinsics: the re-assignment can leave fewer
    # than 8 matches, and an F fitted to few matches can be nearly rank 1; both raised the labelled
    # path's ValueError ("E needs at least 5 points", "initial['F']: expected a rank-2 ...")
    sc = simulate(0, sigma=2.0, off_plane_points=8, rng=seed)
    g = np.random.default_rng(seed)
    x1 = np.vstack([sc.x1, g.uniform(sc.x1.min(0), sc.x1.max(0), (59, 2))])
    x2 = np.vstack([sc.x2, g.uniform(sc.x2.min(0), sc.x2.max(0), (59, 2))])
    K1, K2 = (cv2.decomposeProjectionMatrix(P)[0] for P in (sc.P1, sc.P2))
    try:
        r = fhgraph.estimate(x1, x2, None, K1=K1, K2=K2)
    except fhgraph.DegenerateError:
        return
    assert np.all(np.isfinite(r.F)) and r.R is not None


@pytest.mark.parametrize("calibrated", [False, True])
def test_relief_without_planes_is_the_estimate_of_F_alone(calibrated):
    # relief="estimate" or a number with every match on no plane: nothing has relief (it raised
    # "need at least one array to concatenate")
    sc = simulate(0, sigma=0.5, off_plane_points=30, rng=1)
    kw = {"K1": cv2.decomposeProjectionMatrix(sc.P1)[0], "K2": cv2.decomposeProjectionMatrix(sc.P2)[0]} \
        if calibrated else {}
    labels = np.full(len(sc.x1), -1)
    r0 = fhgraph.estimate(sc.x1, sc.x2, labels, **kw)
    for relief in ("estimate", 2.0):
        r = fhgraph.estimate(sc.x1, sc.x2, labels, relief=relief, **kw)
        assert r.relief == {} and np.allclose(r.F, r0.F, atol=1e-12)


def test_planes_false_with_K_can_end_in_a_rotation_without_crashing():
    # planes=False with intrinsics: the calibrated F-only estimate can choose the rotation model (no F);
    # building the full-length result then called the Sampson error of F = None (AttributeError)
    sc = simulate(2, sigma=2.0, points_per_plane=37, off_plane_points=27, motion="sideways", rng=1139)
    g = np.random.default_rng(1139)
    x1 = np.vstack([sc.x1, g.uniform(sc.x1.min(0), sc.x1.max(0), (38, 2))])
    x2 = np.vstack([sc.x2, g.uniform(sc.x2.min(0), sc.x2.max(0), (38, 2))])
    K1, K2 = (cv2.decomposeProjectionMatrix(P)[0] for P in (sc.P1, sc.P2))
    r = fhgraph.estimate(x1, x2, None, planes=False, K1=K1, K2=K2)
    assert len(r.labels) == len(x1) and np.all(np.isfinite(r.residuals)) and r.R is not None
    assert r.F is not None or r.status == fhgraph.Status.ROTATION_ONLY


def test_a_dominant_homography_that_its_refit_shrinks_is_not_one():
    # planes=False among many wrong matches: the dominant homography had 8 matches under OpenCV's H but
    # only 5 under its DLT refit, and the refit of those kept 3 (ValueError "a homography needs at least 4
    # point matches", found by benchmarks/fuzz_estimate.py); now the search needs 8 after the refit
    sc = simulate(0, sigma=0.5, points_per_plane=5, off_plane_points=8, motion="sideways", rng=5)
    g = np.random.default_rng(5)
    x1 = np.vstack([sc.x1, g.uniform(sc.x1.min(0), sc.x1.max(0), (49, 2))])
    x2 = np.vstack([sc.x2, g.uniform(sc.x2.min(0), sc.x2.max(0), (49, 2))])
    try:
        r = fhgraph.estimate(x1, x2, None, planes=False, relief="estimate")
    except fhgraph.DegenerateError:
        return
    assert len(r.labels) == len(x1) and np.all(np.isfinite(r.residuals)) and np.all(np.isfinite(r.F))


def test_a_wrong_match_that_holds_f_alone_is_an_outlier(monkeypatch):
    """A wrong match 7.6 px off its true epipolar line that F bends to (0.4 px) and that passes the
    leave-one-out test (its leverage 0.94: the other matches cannot check it) is an outlier, and the
    epipole is then within its 99% ellipse (it was 8 standard deviations off)."""
    from fhgraph import api
    from fhgraph.geometry import left_null_vector

    sc, x1, x2 = _leverage_draw(40)
    e = left_null_vector(sc.F)

    def nees(r):
        d = r.e2[:2] / r.e2[2] - e[:2] / e[2]
        return float(d @ np.linalg.solve(r.covariance_e2(), d))

    r = fhgraph.estimate(x1, x2, None, rng=40)
    assert r.labels[282] == OUTLIER and nees(r) < 9.21
    monkeypatch.setattr(api, "LEVERAGE_MAX", 2.0)  # no leverage test: the match stays, the epipole is off
    old = fhgraph.estimate(x1, x2, None, rng=40)
    assert old.labels[282] == -1 and nees(old) > 9.21


def test_the_leverage_test_leaves_matches_without_wrong_ones_alone(monkeypatch):
    from fhgraph import api

    for draw in range(3):
        sc, x1, x2 = _leverage_draw(draw, wrong=0)
        r = fhgraph.estimate(x1, x2, None, rng=draw)
        monkeypatch.setattr(api, "LEVERAGE_MAX", 2.0)
        off = fhgraph.estimate(x1, x2, None, rng=draw)
        monkeypatch.undo()
        assert np.array_equal(r.labels, off.labels) and np.allclose(r.F, off.F, atol=1e-12)


def test_few_matches_on_no_plane_are_not_all_leverage_outliers():
    """One plane and 11 matches on no plane (20 wrong ones too): F's parallax hangs on those 11, so each
    of them holds a large share of it; they are kept (without the n - p > 12 condition 62 of 88 were)."""
    kept = 0
    for seed in range(8):
        sc = simulate(1, sigma=1.0, points_per_plane=60, off_plane_points=11, rng=seed)
        g = np.random.default_rng(seed)
        x1 = np.vstack([sc.x1, g.uniform(-256, 256, (20, 2))])
        x2 = np.vstack([sc.x2, g.uniform(-256, 256, (20, 2))])
        r = fhgraph.estimate(x1, x2, None, rng=0)
        kept += int(np.sum(r.labels[:len(sc.x1)][sc.labels == -1] == -1))
    assert kept >= 68  # 72 with the condition


def test_refit_F_keeps_a_refinement_that_lowers_the_msac_cost_though_one_inlier_leaves():
    """refit_F accepts a refinement by the MSAC cost sum min(S_i, t) over all matches, not by the
    inlier count: here the refined F (exact for all matches but one) loses that one match across the
    bound, and is still the better F by far; a refinement that raises the cost is refused."""
    from fhgraph.detection.robust_f import refit_F

    sc = simulate(2, sigma=0.0, points_per_plane=40, off_plane_points=40, rng=3)
    x1, x2 = sc.x1.copy(), sc.x2.copy()
    F1 = sc.F / np.linalg.norm(sc.F)
    U, S, Vt = np.linalg.svd(F1 * (1 + 2e-3 * np.random.default_rng(0).standard_normal((3, 3))))
    F0 = U @ np.diag([S[0], S[1], 0.0]) @ Vt  # a nearby rank-2 F: every match a little off
    l1 = F1 @ np.r_[x1[0], 1.0]
    n1 = l1[:2] / np.hypot(l1[0], l1[1])
    # match 0 moved 0.6 px off its epipolar line under F1, to the side where F0's line is
    x2[0] = min((x2[0] + s * 0.6 * n1 for s in (1.0, -1.0)), key=lambda y: sampson_F(F0, x1[:1], y[None])[0])
    S0, S1 = sampson_F(F0, x1, x2), sampson_F(F1, x1, x2)
    t = 0.5 * (S0.max() + S1[0])  # the bound between them
    assert S1[0] > t and np.all(S1[1:] < 1e-12) and np.all(S0 < t)  # F1 has one inlier fewer
    assert np.minimum(S1, t).sum() < np.minimum(S0, t).sum()
    opts = PlaneDetectionOptions(F_refinement_rounds=1)
    out = refit_F(F0, x1, x2, t, opts, lambda a, b, F: F1)
    np.testing.assert_allclose(out, F1)
    worse = F0 + 1e-3 * np.eye(3)[::-1]
    assert np.array_equal(refit_F(F0, x1, x2, t, opts, lambda a, b, F: worse), F0)


@pytest.mark.parametrize("sigma", ["auto", "estimate"])
def test_raw_matches_in_normalized_coordinates_are_refused_with_a_measured_sigma(sigma):
    """labels=None measures the noise from probes in pixels (2 and 8 px) and, with "auto", seeks planes at
    1 px or more: on normalized coordinates (pixels / 500) it gave no plane and an F 24 px off, silently.
    Now a ValueError names x1, x2 and the way out (sigma in the matches' units), which works."""
    sc, x1, x2, _ = contaminated(0)
    with pytest.raises(ValueError, match=r"x1, x2: the matches span at most .* pass pixel coordinates, or sigma"):
        fhgraph.estimate(x1 / 500, x2 / 500, None, sigma=sigma)
    r = fhgraph.estimate(x1 / 500, x2 / 500, None, sigma=1 / 500)
    pixels = fhgraph.estimate(x1, x2, None, sigma=1.0)
    err = epipolar_error(r.F, sc.x1_true / 500, sc.x2_true / 500) * 500
    assert len(r.H) == 3 and err < 1.5 * epipolar_error(pixels.F, sc.x1_true, sc.x2_true)


def test_labelled_matches_in_normalized_coordinates_need_a_sigma_in_their_units():
    """With labels the default sigma is 1 px; on coordinates that span 1 unit the collinearity test at
    the noise called every plane degenerate (a DegenerateError about collinear points; ViewGraph's too).
    Now a ValueError names sigma; with sigma in the matches' units the estimate is the pixel one scaled."""
    sc = simulate(2, sigma=1.0, rng=1)
    with pytest.raises(ValueError, match=r"sigma: 1 \(the default 'auto' with labels given\) is more than 1/16 of "
                                         r"the extent of the matches \(x1, x2 span at most 0.9"):
        fhgraph.estimate(sc.x1 / 500, sc.x2 / 500, sc.labels)
    with pytest.raises(ValueError, match=r"sigma: 1 \(the graph's sigma\) is more .* \(x_i, x_j span"):
        fhgraph.ViewGraph().add_pair(0, 1, sc.x1 / 500, sc.x2 / 500, sc.labels)
    r = fhgraph.estimate(sc.x1 / 500, sc.x2 / 500, sc.labels, sigma=1 / 500)
    pixels = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    S = np.diag([500.0, 500.0, 1.0])  # pixels = S normalized
    F = S.T @ pixels.F @ S
    np.testing.assert_allclose(r.F / np.linalg.norm(r.F) * np.sign(np.vdot(r.F, F)), F / np.linalg.norm(F), atol=1e-8)


def test_labelled_matches_repeated_exactly_are_warned_of():
    """Every copy of a match counts as one more observation (the estimate weights it more, its
    covariances are too small): with labels, a warning names the repeats; distinct matches raise none."""
    sc = simulate(3, sigma=1.0, rng=0)
    with pytest.warns(UserWarning, match=r"x1, x2: 12 of 92 matches repeat another exactly"):
        fhgraph.estimate(np.vstack([sc.x1, sc.x1[:12]]), np.vstack([sc.x2, sc.x2[:12]]),
                         np.r_[sc.labels, sc.labels[:12]])
    with pytest.warns(UserWarning, match=r"x1, x2: 12 of 92 matches repeat another exactly"):  # -2: left out
        fhgraph.estimate(np.vstack([sc.x1, sc.x1[:12], [[0.0, 0.0]]]), np.vstack([sc.x2, sc.x2[:12], [[9.0, 9.0]]]),
                         np.r_[sc.labels, sc.labels[:12], -2])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fhgraph.estimate(sc.x1, sc.x2, sc.labels)


def test_copies_of_a_few_wrong_matches_do_not_collapse_the_noise_level():
    """The planar check of the noise estimate fits one homography to the matches: copies of 4 matches
    (both points repeated exactly) fit it exactly: 6 wrong matches repeated 16 times took the noise level
    to its 1e-3 px floor (on the first 500-match scene of benchmarks/bench_raw.py F's error (18) went
    0.175 -> 0.411 px). It counts each distinct match once: the noise level and F are about those of the
    matches without the copies."""
    sc, x1, x2, good = contaminated(0)
    wrong = np.flatnonzero(~good)[:6]
    X1, X2 = np.vstack([x1] + [x1[wrong]] * 15), np.vstack([x2] + [x2[wrong]] * 15)
    s, s0 = robust_sigma(X1, X2), robust_sigma(x1, x2)
    assert s == pytest.approx(s0, rel=0.05) and s > 0.5
    r, r0 = fhgraph.estimate(X1, X2, None), fhgraph.estimate(x1, x2, None)
    assert epipolar_error(r.F, sc.x1_true, sc.x2_true) < 1.2 * epipolar_error(r0.F, sc.x1_true, sc.x2_true)
