import dataclasses

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from scipy.stats import chi2

from fhgraph.geometry import left_null_vector, sampson_F, sampson_H, skew, to_homogeneous
from fhgraph.metrics import compatibility, transfer_error
from fhgraph import detect_planes, verify_labels
from fhgraph.detection import PlaneDetectionOptions, compatible_homography, inlier_thresholds
from fhgraph.detection.compatible import compatible_batch
from fhgraph.detection.support import hypothesis_errors
from fhgraph.simulate import simulate


def scene_with_outliers(seed, sigma=1.0, fraction=0.25):
    """simulate(3, ...) plus random matches anywhere in the image (``fraction`` of all matches)."""
    rng = np.random.default_rng(seed)
    sc = simulate(3, sigma=sigma, points_per_plane=60, off_plane_points=60, rng=rng)
    m = int(round(fraction * len(sc.x1) / (1.0 - fraction)))
    x1 = np.vstack([sc.x1, rng.uniform(-256, 256, (m, 2))])
    x2 = np.vstack([sc.x2, rng.uniform(-256, 256, (m, 2))])
    return sc, x1, x2, np.concatenate([sc.labels, np.full(m, -1)])


def misclassification(found, true):
    """1 - (matches after the best one-to-one matching of found planes to true planes) / N.

    -1 (outliers and off-plane points) is one class and is matched to -1.
    """
    f_ids, t_ids = np.unique(found[found >= 0]), np.unique(true[true >= 0])
    agree = np.sum((found < 0) & (true < 0))
    if len(f_ids) and len(t_ids):
        C = np.array([[np.sum((found == f) & (true == t)) for t in t_ids] for f in f_ids])
        r, c = linear_sum_assignment(-C)
        agree += C[r, c].sum()
    return 1.0 - agree / len(true)


def oracle_labels(sc, x1, x2, sigma):
    """What the true homographies say: the plane of least Sampson error (15) if below the bound."""
    _, t_H = inlier_thresholds(sigma)
    E = np.stack([sampson_H(sc.H[k], x1, x2) for k in sorted(sc.H)])
    lab = np.argmin(E, axis=0)
    lab[E.min(axis=0) >= t_H] = -1
    return lab


# -- thresholds and the compatible homography --------------------------------------------------------

@pytest.mark.parametrize("level", [0.9, 0.95, 0.99, 0.999])
def test_thresholds_are_chi_square_quantiles(level):
    t_F, t_H = inlier_thresholds(sigma=0.5, level=level)
    assert t_F == pytest.approx(0.25 * chi2.ppf(level, 1), rel=1e-12)
    assert t_H == pytest.approx(0.25 * chi2.ppf(level, 2), rel=1e-12)


def test_compatible_homography_is_exact_on_noise_free_data():
    sc = simulate(2, sigma=0.0, rng=3)
    for k, H_true in sc.H.items():
        idx = np.flatnonzero(sc.labels == k)
        for sample in (idx[:3], idx[10:13], idx):  # two minimal samples and all points
            H = compatible_homography(sc.F, sc.x1[sample], sc.x2[sample])
            assert compatibility(H, sc.F) < 1e-10
            assert transfer_error(H, sc.x1[idx], sc.x2[idx]) < 1e-8
            assert np.linalg.norm(H) == pytest.approx(1.0)
        # and it is the true homography
        Ht = H_true / np.linalg.norm(H_true)
        assert min(np.linalg.norm(H - Ht), np.linalg.norm(H + Ht)) < 1e-8


def test_compatible_homography_of_points_off_the_plane_is_another_plane():
    sc = simulate(1, sigma=0.0, off_plane_points=10, rng=4)
    off = np.flatnonzero(sc.labels < 0)[:3]
    H = compatible_homography(sc.F, sc.x1[off], sc.x2[off])
    assert compatibility(H, sc.F) < 1e-10  # still compatible: the plane through the three 3D points
    assert transfer_error(H, sc.x1[off], sc.x2[off]) < 1e-8
    assert transfer_error(H, sc.x1[sc.labels == 0], sc.x2[sc.labels == 0]) > 1.0


def test_batched_internals_agree_with_the_geometry_module():
    sc = simulate(2, sigma=1.0, rng=5)
    Hs = np.stack([sc.H[0], sc.H[1], np.eye(3)])
    E = hypothesis_errors(Hs, to_homogeneous(sc.x1), sc.x2)
    for H, e in zip(Hs, E):
        np.testing.assert_allclose(e, sampson_H(H, sc.x1, sc.x2), rtol=1e-9, atol=1e-12)
    s0 = simulate(2, sigma=0.0, rng=5)
    e2 = left_null_vector(s0.F)
    triples = np.array([[0, 1, 2], [3, 7, 11], [20, 25, 30]])
    Hb, ok = compatible_batch(skew(e2) @ s0.F, e2, to_homogeneous(s0.x1)[triples], to_homogeneous(s0.x2)[triples])
    assert ok.all()
    for H, t in zip(Hb, triples):
        Href = compatible_homography(s0.F, s0.x1[t], s0.x2[t])
        Hn = H / np.linalg.norm(H)
        assert min(np.linalg.norm(Hn - Href), np.linalg.norm(Hn + Href)) < 1e-8


def test_compatible_homography_rejects_collinear_points():
    sc = simulate(1, sigma=0.0, rng=6)
    x1 = np.array([[0.0, 0.0], [10.0, 10.0], [20.0, 20.0]])
    with pytest.raises(ValueError, match="collinear"):
        compatible_homography(sc.F, x1, x1 + 1.0)


# -- detect_planes -----------------------------------------------------------------------------------

#: sigma = 1 scenes in which the true homographies classify the noisy points with < 5 % error: in
#: others, planes cross so that up to a third of their points lie within the noise bound of another
#: plane, and no two-view method can tell them apart (checked below for each seed)
WELL_POSED_SEEDS = [3, 6, 8, 15]


@pytest.mark.parametrize("seed", WELL_POSED_SEEDS)
def test_detect_planes_recovers_the_planes_among_25_percent_outliers(seed):
    sc, x1, x2, true = scene_with_outliers(seed, sigma=1.0, fraction=0.25)
    floor = misclassification(oracle_labels(sc, x1, x2, 1.0), true)
    assert floor < 0.05  # the scene is well posed
    labels = detect_planes(x1, x2, sigma=1.0, rng=seed)
    assert labels.max() == 2
    err = misclassification(labels, true)
    assert err < 0.06
    assert err <= floor + 0.03


@pytest.mark.parametrize("seed", range(5))
def test_detect_planes_is_as_good_as_the_true_homographies(seed):
    sc, x1, x2, true = scene_with_outliers(seed, sigma=0.5, fraction=0.3)
    labels = detect_planes(x1, x2, sigma=0.5, rng=seed)
    assert labels.max() == 2
    floor = misclassification(oracle_labels(sc, x1, x2, 0.5), true)
    assert misclassification(labels, true) <= floor + 0.03


def test_labels_are_numbered_by_decreasing_size():
    rng = np.random.default_rng(7)
    sc = simulate(3, sigma=0.5, points_per_plane=60, off_plane_points=30, rng=rng)
    keep = np.concatenate([np.flatnonzero(sc.labels == 0)[:25], np.flatnonzero(sc.labels == 1)[:60],
                           np.flatnonzero(sc.labels == 2)[:40], np.flatnonzero(sc.labels < 0)])
    labels = detect_planes(sc.x1[keep], sc.x2[keep], sigma=0.5, rng=0)
    sizes = np.bincount(labels[labels >= 0])
    assert len(sizes) == 3
    assert np.all(np.diff(sizes) <= 0)
    assert labels.dtype == np.int64 and labels.shape == (len(keep),)


def test_same_seed_same_labels():
    _, x1, x2, _ = scene_with_outliers(11, sigma=1.0)
    a = detect_planes(x1, x2, sigma=1.0, rng=5)
    b = detect_planes(x1, x2, sigma=1.0, rng=np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)


def test_outliers_of_F_are_never_on_a_plane():
    sc, x1, x2, _ = scene_with_outliers(3, sigma=1.0)
    for F in (sc.F, None):
        labels = detect_planes(x1, x2, sigma=1.0, F=F, rng=0)
        t_F, _ = inlier_thresholds(1.0)
        on = labels >= 0
        assert on.sum() > 150
        if F is not None:
            assert np.all(sampson_F(F, x1[on], x2[on]) < t_F)


def test_plane_points_are_inliers_of_a_homography_fitted_to_them():
    from fhgraph import estimate_homography

    sc, x1, x2, true = scene_with_outliers(6, sigma=1.0)
    labels = detect_planes(x1, x2, sigma=1.0, rng=0)
    _, t_H = inlier_thresholds(1.0)
    # one found plane per true plane, each holding most of its true plane's points
    assert labels.max() + 1 == len(sc.H) == 3
    majority = [np.bincount(labels[(true == k) & (labels >= 0)], minlength=3) for k in sorted(sc.H)]
    owner = [int(np.argmax(c)) for c in majority]
    assert sorted(owner) == [0, 1, 2]
    for k, c in zip(sorted(sc.H), majority):
        assert c.max() > 0.5 * np.sum(true == k)
    for k in range(labels.max() + 1):
        m = labels == k
        H = estimate_homography(x1[m], x2[m], sigma=1.0).H
        assert np.mean(sampson_H(H, x1[m], x2[m]) < t_H) > 0.95


def test_four_point_ransac_without_F_finds_the_planes():
    sc = simulate(2, sigma=0.5, points_per_plane=50, off_plane_points=0, rng=8)
    labels = detect_planes(sc.x1, sc.x2, sigma=0.5, rng=0, options={"estimate_F": False})
    assert labels.max() == 1
    assert misclassification(labels, sc.labels) < 0.05


def test_max_planes_and_min_points():
    _, x1, x2, _ = scene_with_outliers(3, sigma=1.0)
    assert detect_planes(x1, x2, sigma=1.0, rng=0, max_planes=1).max() == 0
    assert np.all(detect_planes(x1, x2, sigma=1.0, rng=0, min_points=200) == -1)


def test_collinear_points_are_not_a_plane():
    t = np.linspace(-200, 200, 40)
    x1 = np.column_stack([t, 0.5 * t + 3.0])
    x2 = np.column_stack([0.9 * t + 5.0, 0.45 * t - 1.0])
    x1 += np.random.default_rng(0).normal(0.0, 0.1, x1.shape)
    labels = detect_planes(x1, x2, sigma=0.5, rng=0, options={"estimate_F": False})
    assert np.all(labels == -1)


# -- verify_labels -----------------------------------------------------------------------------------

def test_verify_labels_removes_mislabelled_points_and_keeps_true_ones():
    sc = simulate(3, sigma=1.0, points_per_plane=60, off_plane_points=60, rng=9)
    _, t_H = inlier_thresholds(1.0)
    off = np.flatnonzero(sc.labels < 0)
    far = off[sampson_H(sc.H[0], sc.x1[off], sc.x2[off]) > 25 * t_H][:5]
    assert len(far) == 5
    labels = sc.labels.copy()
    labels[far] = 0
    out, report = verify_labels(sc.x1, sc.x2, labels, sigma=1.0)
    assert np.all(out[far] == -1)
    for k in range(3):
        true_k = sc.labels == k
        assert np.sum(out[true_k] == k) >= 57  # about 1 % of true points fail at level 0.99
        assert report[k] == {"given": int((labels == k).sum()), "kept": int((out == k).sum())}
    assert report[0]["given"] == 65
    assert np.all(out[sc.labels < 0] == -1)


def test_verify_labels_with_given_H_and_dropping_small_planes():
    sc = simulate(2, sigma=0.5, points_per_plane=30, off_plane_points=10, rng=10)
    labels = sc.labels.copy()
    labels[np.flatnonzero(sc.labels < 0)[:3]] = 5  # a "plane" of 3 points
    out, report = verify_labels(sc.x1, sc.x2, labels, H={0: sc.H[0]}, sigma=0.5)
    assert report[5] == {"given": 3, "kept": 0}
    assert np.all(out[labels == 5] == -1)
    _, t_H = inlier_thresholds(0.5)
    expect = (sc.labels == 0) & (sampson_H(sc.H[0], sc.x1, sc.x2) < t_H)
    np.testing.assert_array_equal(out == 0, expect)


def test_verify_labels_of_detected_planes_changes_little():
    _, x1, x2, _ = scene_with_outliers(15, sigma=1.0)
    labels = detect_planes(x1, x2, sigma=1.0, rng=0)
    out, report = verify_labels(x1, x2, labels, sigma=1.0)
    assert sorted(report) == sorted(set(labels[labels >= 0]))
    assert np.all(out[labels < 0] == -1)
    assert np.sum(out != labels) <= 0.03 * np.sum(labels >= 0)


# -- misuse ------------------------------------------------------------------------------------------

def test_bad_input_names_the_argument():
    sc = simulate(1, sigma=1.0, rng=1)
    x1, x2 = sc.x1.copy(), sc.x2
    bad = x1.copy()
    bad[3, 0] = np.nan
    with pytest.raises(ValueError, match="x1"):
        detect_planes(bad, x2)
    with pytest.raises(ValueError, match="x2"):
        detect_planes(x1, x2[:, :1])
    with pytest.raises(ValueError, match="x1 and x2"):
        detect_planes(x1, x2[:-1])
    with pytest.raises(TypeError, match="x1"):
        detect_planes("points", x2)
    for s in (0.0, -1.0, np.inf):
        with pytest.raises(ValueError, match="sigma"):
            detect_planes(x1, x2, sigma=s)
    with pytest.raises(ValueError, match="min_points"):
        detect_planes(x1, x2, min_points=3)
    with pytest.raises(ValueError, match="max_planes"):
        detect_planes(x1, x2, max_planes=0)
    with pytest.raises(ValueError, match="confidence"):
        detect_planes(x1, x2, confidence=1.0)
    with pytest.raises(ValueError, match="level"):
        detect_planes(x1, x2, level=1.5)
    with pytest.raises(ValueError, match="F: expected shape"):
        detect_planes(x1, x2, F=np.eye(2))
    with pytest.raises(ValueError, match=r"options: unknown option name\(s\) \['iters'\]"):
        detect_planes(x1, x2, options={"iters": 10})
    with pytest.raises(TypeError, match="options"):
        detect_planes(x1, x2, options=["max_iterations"])
    with pytest.raises(TypeError, match="rng"):
        detect_planes(x1, x2, rng="seed")


def test_bad_options_name_the_field():
    with pytest.raises(ValueError, match="batch_size"):
        PlaneDetectionOptions(batch_size=0)
    with pytest.raises(ValueError, match="F_method"):
        PlaneDetectionOptions(F_method="ransac")
    with pytest.raises(ValueError, match="refit"):
        PlaneDetectionOptions(refit="lm")
    with pytest.raises(TypeError, match="compatible"):
        PlaneDetectionOptions(compatible=1)
    with pytest.raises(ValueError, match="min_width"):
        PlaneDetectionOptions(min_width=-1.0)
    with pytest.raises(ValueError, match="max_nfa"):
        PlaneDetectionOptions(max_nfa=0.0)
    with pytest.raises(ValueError, match="labelling"):
        PlaneDetectionOptions(labelling="graphcut")
    for name, bad in (("smoothness", -1.0), ("smoothness", float("nan")), ("label_cost", float("inf")),
                      ("label_cost", True), ("neighbours", 0), ("neighbours", 2.5), ("local_samples", -1)):
        with pytest.raises(ValueError, match=name):
            PlaneDetectionOptions(**{name: bad})
    opts = PlaneDetectionOptions(max_iterations=500)
    assert dataclasses.replace(opts, batch_size=50).max_iterations == 500


def test_energy_labelling_beats_nearest_plane_labelling_on_average():
    """Over 14 scenes with points off the planes and 25% outliers (measured: 6.6% against 7.5%; single
    scenes go either way, where crossing planes share points within the noise)."""
    energy, nearest = [], []
    for seed in WELL_POSED_SEEDS + list(range(20, 30)):
        sc, x1, x2, true = scene_with_outliers(seed, sigma=1.0, fraction=0.25)
        energy.append(misclassification(detect_planes(x1, x2, sigma=1.0, rng=seed), true))
        nearest.append(misclassification(
            detect_planes(x1, x2, sigma=1.0, rng=seed, options={"labelling": "nearest"}), true))
    assert np.mean(energy) < np.mean(nearest)


def test_energy_labelling_without_local_samples_or_with_one_neighbour_still_works():
    sc, x1, x2, true = scene_with_outliers(3, sigma=1.0, fraction=0.25)
    for opts in ({"local_samples": 0}, {"neighbours": 1}):
        labels = detect_planes(x1, x2, sigma=1.0, rng=3, options=opts)
        assert misclassification(labels, true) < 0.06
    # without the smoothness term a chance plane of points off the planes can pass: valid labels only
    labels = detect_planes(x1, x2, sigma=1.0, rng=3, options={"smoothness": 0.0})
    assert labels.shape == (len(x1),) and labels.min() >= -1


def test_verify_labels_bad_input():
    sc = simulate(1, sigma=1.0, rng=2)
    with pytest.raises(ValueError, match="labels"):
        verify_labels(sc.x1, sc.x2, sc.labels[:-1])
    with pytest.raises(TypeError, match="labels"):
        verify_labels(sc.x1, sc.x2, "labels")
    with pytest.raises(ValueError, match="sigma"):
        verify_labels(sc.x1, sc.x2, sc.labels, sigma=0)
    with pytest.raises(TypeError, match="H"):
        verify_labels(sc.x1, sc.x2, sc.labels, H=[np.eye(3)])
    with pytest.raises(ValueError, match="H: plane 3"):
        verify_labels(sc.x1, sc.x2, sc.labels, H={3: np.eye(3)})
    with pytest.raises(ValueError, match=r"H\[0\]"):
        verify_labels(sc.x1, sc.x2, sc.labels, H={0: np.zeros((3, 3))})
    with pytest.raises(ValueError, match="level"):
        verify_labels(sc.x1, sc.x2, sc.labels, level=0.0)


def test_old_import_path_gives_the_same_objects():
    import fhgraph
    from fhgraph import detection, planes

    assert planes.detect_planes is fhgraph.detect_planes
    assert planes.verify_labels is fhgraph.verify_labels
    assert planes.PlaneDetectionOptions is detection.PlaneDetectionOptions
    assert planes.compatible_homography is detection.compatible_homography
    assert planes.inlier_thresholds is detection.inlier_thresholds


def test_noise_of_the_exclusive_plane_test():
    """noise=sigma is the default (the same tolerance, the same labels); a bad noise names itself."""
    _, x1, x2, _ = scene_with_outliers(11, sigma=1.0)
    np.testing.assert_array_equal(detect_planes(x1, x2, sigma=1.0, rng=5, noise=1.0),
                                  detect_planes(x1, x2, sigma=1.0, rng=5))
    for bad in (-1.0, 0.0, float("nan"), "x"):
        with pytest.raises((ValueError, TypeError), match="noise"):
            detect_planes(x1, x2, sigma=1.0, noise=bad)
