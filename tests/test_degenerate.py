"""Degenerate and near-degenerate data a user can hit, with exact message checks where fhgraph raises.

Cases that once revealed bugs (arbitrary F or H returned as "converged" for undetermined data) are
kept as regression tests.
"""

import warnings

import numpy as np
import pytest

import fhgraph
from fhgraph import DegenerateError, Status
from fhgraph.geometry import camera_centre, project, to_homogeneous
from fhgraph.metrics import compatibility, epipolar_error, transfer_error
from fhgraph.simulate import simulate

ALL = [("joint", "reduced"), ("joint", "full"), ("separate", "reduced"), ("linear", "reduced")]
NONLINEAR = [("joint", "reduced"), ("joint", "full"), ("separate", "reduced")]


def relabel(labels, old, new):
    out = labels.copy()
    out[labels == old] = new
    return out


def h_error(r, sc, labels=None):
    """Largest transfer error (17) on the true points of each estimated plane, pixels."""
    labels = sc.labels if labels is None else labels
    return max(transfer_error(H, sc.x1_true[labels == k], sc.x2_true[labels == k]) for k, H in r.H.items())


def assert_finite(r):
    assert np.all(np.isfinite(r.F)) and all(np.all(np.isfinite(H)) for H in r.H.values())
    assert np.isfinite(r.final_cost) and np.all(np.isfinite(r.residuals))
    assert isinstance(r.status, Status)


def one_plane_message(n_off, pid):
    return (f"all points but {n_off} lie on plane {pid}: F is not determined (it needs at least 2 points off the "
            "plane, or a second plane); the homography still is: use fhgraph.estimate_homography(x1, x2) for it "
            "alone")


def collinear_message(x, pid, view, limit=1.0):
    p = x - x.mean(axis=0)
    s = np.linalg.svd(p, compute_uv=False)
    n = len(x)
    return (f"plane {pid}: its {n} points are (nearly) collinear in {view} (RMS distance {s[1] / np.sqrt(n):.3g} px "
            f"to their best line, not more than {limit:.3g} px, the noise level), so its homography is not "
            "determined; label them -1 or add points that span the plane")


# -- all points on one plane ---------------------------------------------------------------------
@pytest.mark.parametrize("sigma", [0.0, 0.5])
@pytest.mark.parametrize("n_off", [0, 1])
@pytest.mark.parametrize("method", ["joint", "separate"])
def test_one_plane_and_fewer_than_two_other_points_is_degenerate(method, n_off, sigma):
    sc = simulate(1, sigma=sigma, off_plane_points=n_off, rng=5)
    labels = relabel(sc.labels, 0, 3)
    with pytest.raises(DegenerateError) as exc:
        fhgraph.estimate(sc.x1, sc.x2, labels, method=method)
    assert str(exc.value) == one_plane_message(n_off, 3)


@pytest.mark.parametrize("method", ["lm", "linear"])
@pytest.mark.parametrize("seed", [5, 6])
def test_estimate_homography_is_exact_when_all_points_lie_on_one_plane(method, seed):
    sc = simulate(1, sigma=0.0, off_plane_points=0, rng=seed)
    r = fhgraph.estimate_homography(sc.x1, sc.x2, method=method)
    assert transfer_error(r.H, sc.x1_true, sc.x2_true) < 1e-8
    assert r.status == (Status.CONVERGED if method == "lm" else Status.LINEAR)
    assert r.final_cost < 1e-12


@pytest.mark.parametrize("n_off", [0, 1])
def test_linear_method_with_one_plane_and_fewer_than_two_other_points_is_degenerate(n_off):
    sc = simulate(1, sigma=0.0, off_plane_points=20, rng=5)
    keep = np.r_[np.flatnonzero(sc.labels == 0), np.flatnonzero(sc.labels < 0)[:n_off]]
    try:
        r = fhgraph.estimate(sc.x1[keep], sc.x2[keep], sc.labels[keep], method="linear")
    except DegenerateError as exc:
        assert str(exc) == one_plane_message(n_off, 0)
    else:
        off = sc.labels < 0  # the returned F, checked on points it was not given
        assert epipolar_error(r.F, sc.x1_true[off], sc.x2_true[off]) < 1e-6


@pytest.mark.parametrize("method", ["joint", "separate", "linear"])
def test_unlabelled_planar_scene_is_degenerate(method):
    sc = simulate(1, sigma=0.0, off_plane_points=0, rng=5)
    with pytest.raises(DegenerateError):
        fhgraph.estimate(sc.x1, sc.x2, np.full(len(sc.x1), -1), method=method)


# -- one plane and exactly two other points -------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("method,parameterization", ALL)
def test_one_plane_and_two_other_points_is_exact_on_noise_free_data(method, parameterization, seed):
    sc = simulate(1, sigma=0.0, off_plane_points=2, rng=seed)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=method, parameterization=parameterization)
    assert epipolar_error(r.F, sc.x1_true, sc.x2_true) < 1e-8
    assert h_error(r, sc) < 1e-8
    assert r.status in (Status.CONVERGED, Status.LINEAR)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
@pytest.mark.parametrize("method,parameterization", NONLINEAR)
def test_one_plane_and_two_other_points_works_with_noise(method, parameterization, seed):
    sc = simulate(1, sigma=0.5, off_plane_points=2, rng=seed)
    opts = fhgraph.SolverOptions()
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=method, parameterization=parameterization,
                         sigma=0.5, options=opts)
    assert_finite(r)
    # seed 2 has its epipole near infinity, so two epipolar lines meet at a grazing angle and LM crawls
    # along a curved valley: without the restarts of a slow solve it stopped at the iteration limit
    # (reduced 4.2812, full 4.2684 px^2); with them both forms converge to one minimum
    assert r.status == Status.CONVERGED
    assert epipolar_error(r.F, sc.x1_true, sc.x2_true) < 2.0
    assert h_error(r, sc) < 2.0
    if method == "joint":
        assert compatibility(r.H[0], r.F) < 1e-10
        other = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=0.5, options=opts,
                                 parameterization="full" if parameterization == "reduced" else "reduced")
        assert r.final_cost == pytest.approx(other.final_cost, rel=1e-7)


# -- planes only ----------------------------------------------------------------------------------
@pytest.mark.parametrize("n_planes", [2, 3])
@pytest.mark.parametrize("method,parameterization", ALL)
def test_planes_and_no_other_point_are_exact_on_noise_free_data(method, parameterization, n_planes):
    sc = simulate(n_planes, sigma=0.0, off_plane_points=0, rng=n_planes)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=method, parameterization=parameterization)
    assert epipolar_error(r.F, sc.x1_true, sc.x2_true) < 1e-8
    assert h_error(r, sc) < 1e-8
    assert sorted(r.H) == list(range(n_planes))


@pytest.mark.parametrize("method,parameterization", NONLINEAR)
def test_two_planes_and_no_other_point_converge_with_noise(method, parameterization):
    sc = simulate(2, sigma=0.5, off_plane_points=0, rng=0)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=method, parameterization=parameterization, sigma=0.5)
    assert_finite(r)
    assert r.status == Status.CONVERGED
    assert epipolar_error(r.F, sc.x1_true, sc.x2_true) < 2.0 and h_error(r, sc) < 2.0


# -- collinear plane points -----------------------------------------------------------------------
def off_line(p, d):
    """Collinear points p (n, 2) moved off their line by +-d, alternating."""
    t = (p[-1] - p[0]) / np.linalg.norm(p[-1] - p[0])
    return p + (d * (-1.0) ** np.arange(len(p)))[:, None] * np.array([-t[1], t[0]])


def collinear_plane_scene(rng=3):
    """A 2-plane scene whose plane 1 is replaced by points on one 3D line of that plane."""
    sc = simulate(2, sigma=0.0, rng=rng)
    X = sc.X.copy()
    m = sc.labels == 1
    a, b = X[m][0], X[m][1]
    X[m] = a + np.linspace(-1.0, 1.0, m.sum())[:, None] * (b - a)
    return sc, project(sc.P1, X), project(sc.P2, X), m


@pytest.mark.parametrize("sigma", [1.0, "estimate"])
@pytest.mark.parametrize("method", ["joint", "separate", "linear"])
def test_collinear_plane_points_raise_degenerate_error_naming_the_plane(method, sigma):
    sc, x1, x2, m = collinear_plane_scene()
    # move the points of view 1 off their line by +-d (alternating) so that the distance in the
    # message is well defined (exactly collinear points give a distance of rounding noise)
    x1 = x1.copy()
    x1[m] = off_line(x1[m], 0.3 if sigma == 1.0 else 1e-9 * np.ptp(x1[m], axis=0).max())
    labels = relabel(sc.labels, 1, 4)
    with pytest.raises(DegenerateError) as exc:
        fhgraph.estimate(x1, x2, labels, method=method, sigma=sigma)
    if sigma == 1.0:
        assert str(exc.value) == collinear_message(x1[m], 4, "view 1")
    else:  # the limit is then relative to the spread of the points
        s = np.linalg.svd(x1[m] - x1[m].mean(axis=0), compute_uv=False)
        limit = 1e-6 * s[0] / np.sqrt(m.sum())
        assert str(exc.value) == collinear_message(x1[m], 4, "view 1", limit)


def test_plane_seen_edge_on_in_view_2_raises_degenerate_error_naming_view_2():
    """Points of a plane through camera 2's centre: spread in view 1, on one line in view 2."""
    sc = simulate(1, sigma=0.0, rng=8)
    C2 = camera_centre(sc.P2)
    C2 = C2[:3] / C2[3]
    off = np.flatnonzero(sc.labels < 0)
    P, Q = sc.X[off[0]], sc.X[off[1]]
    g = np.random.default_rng(0)
    t = g.uniform(0.0, 1.0, (12, 1))
    u = g.uniform(0.05, 0.3, (12, 1))
    X = P + t * (Q - P) + u * (C2 - P)
    for Pm in (sc.P1, sc.P2):
        assert np.all((X @ Pm[2, :3] + Pm[2, 3]) > 0)  # in front of both cameras
    x1 = np.vstack([project(sc.P1, X), sc.x1[off]])
    x2 = np.vstack([off_line(project(sc.P2, X), 0.3), sc.x2[off]])  # 0.3 px: a well-defined distance
    labels = np.r_[np.full(12, 2), np.full(len(off), -1)]
    with pytest.raises(DegenerateError) as exc:
        fhgraph.estimate(x1, x2, labels)
    assert str(exc.value) == collinear_message(x2[:12], 2, "view 2")


def test_estimate_homography_on_collinear_points_raises_degenerate_error():
    sc, x1, x2, m = collinear_plane_scene()
    with pytest.raises(DegenerateError) as exc:
        fhgraph.estimate_homography(x1[m], x2[m])
    assert str(exc.value) == "the points are collinear in view 1: the homography is not determined"


def all_but_one_collinear_scene():
    """Plane 0 given by 5 points on one 3D line of the plane and 1 point off that line, plus 20 points
    on no plane: the plane's 6 points do not determine H alone (4 points, no 3 collinear, are needed),
    but with F they do (H = A - e2 v^T leaves 3 unknowns)."""
    sc = simulate(1, sigma=0.0, rng=3)
    m = sc.labels == 0
    Xp = sc.X[m]
    X = np.vstack([Xp[0] + np.linspace(-1.0, 1.0, 5)[:, None] * (Xp[1] - Xp[0]), Xp[2:3], sc.X[~m]])
    labels = np.r_[np.zeros(6, int), np.full((~m).sum(), -1)]
    return sc, project(sc.P1, X), project(sc.P2, X), labels


def test_joint_recovers_a_plane_whose_points_but_one_are_collinear():
    sc, x1, x2, labels = all_but_one_collinear_scene()
    r = fhgraph.estimate(x1, x2, labels)
    m = sc.labels == 0
    assert transfer_error(r.H[0], sc.x1_true[m], sc.x2_true[m]) < 1e-8
    assert epipolar_error(r.F, sc.x1_true, sc.x2_true) < 1e-8


@pytest.mark.parametrize("how", ["separate", "linear", "estimate_homography"])
def test_plane_whose_points_but_one_are_collinear_is_degenerate_without_F(how):
    sc, x1, x2, labels = all_but_one_collinear_scene()
    with pytest.raises(DegenerateError, match="plane 0|collinear"):
        if how == "estimate_homography":
            fhgraph.estimate_homography(x1[labels == 0], x2[labels == 0])
        else:
            fhgraph.estimate(x1, x2, labels, method=how)


# -- epipole at infinity --------------------------------------------------------------------------
@pytest.mark.parametrize("n_planes", [0, 1, 2])
@pytest.mark.parametrize("method,parameterization", ALL)
def test_epipole_at_infinity_is_exact_on_noise_free_data(method, parameterization, n_planes):
    sc = simulate(n_planes, sigma=0.0, motion="sideways", rng=n_planes)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=method, parameterization=parameterization)
    assert abs(r.e2[2]) < 1e-12
    assert epipolar_error(r.F, sc.x1_true, sc.x2_true) < 1e-8
    if n_planes:
        assert h_error(r, sc) < 1e-8


E2_MESSAGE = ("covariance_e2: the epipole is at infinity or farther than 1e6 px from the points of view 2; its pixel "
              "covariance is not meaningful. Use covariance_e2(homogeneous=True) for the covariance on the unit sphere")


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("method,parameterization", NONLINEAR)
def test_epipole_at_infinity_with_noise_converges_and_has_a_covariance(method, parameterization, seed):
    sc = simulate(2, sigma=1.0, motion="sideways", rng=seed)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=method, parameterization=parameterization)
    assert_finite(r)
    assert r.status == Status.CONVERGED
    assert r.final_cost <= r.initial_cost * (1 + 1e-12) or method == "separate"
    try:
        C = r.covariance_e2()
    except ValueError as exc:
        assert str(exc) == E2_MESSAGE
    else:
        assert C.shape == (2, 2) and np.all(np.isfinite(C))
    Ch = r.covariance_e2(homogeneous=True)
    assert Ch.shape == (2, 2) and np.all(np.isfinite(Ch))
    np.testing.assert_allclose(Ch, Ch.T)
    assert np.all(np.linalg.eigvalsh(Ch) > 0)


@pytest.mark.parametrize("method,parameterization", NONLINEAR)
def test_exact_epipole_at_infinity_has_no_pixel_covariance(method, parameterization):
    sc = simulate(2, sigma=0.0, motion="sideways", rng=1)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=method, parameterization=parameterization)
    with pytest.raises(ValueError) as exc:
        r.covariance_e2()
    assert str(exc.value) == E2_MESSAGE
    Ch = r.covariance_e2(homogeneous=True)
    assert np.all(np.isfinite(Ch)) and np.all(np.linalg.eigvalsh(Ch) > 0)


# -- duplicate matches ----------------------------------------------------------------------------
def repeated(sc, times=5):
    """Indices of the scene with one off-plane match and one plane-0 match repeated `times` more times."""
    off, on = np.flatnonzero(sc.labels < 0)[0], np.flatnonzero(sc.labels == 0)[0]
    return np.r_[np.arange(len(sc.x1)), np.repeat(off, times), np.repeat(on, times)]


@pytest.mark.parametrize("method,parameterization", ALL)
def test_repeated_matches_keep_the_noise_free_result_exact(method, parameterization):
    sc = simulate(2, sigma=0.0, rng=3)
    i = repeated(sc)
    with pytest.warns(UserWarning, match="10 of 70 matches repeat another exactly"):
        r = fhgraph.estimate(sc.x1[i], sc.x2[i], sc.labels[i], method=method, parameterization=parameterization)
    assert_finite(r)
    assert epipolar_error(r.F, sc.x1_true, sc.x2_true) < 1e-8
    assert h_error(r, sc) < 1e-8


@pytest.mark.parametrize("method,parameterization", ALL)
def test_repeated_matches_with_noise_give_finite_estimates(method, parameterization):
    sc = simulate(2, sigma=1.0, rng=3)
    i = repeated(sc)
    with pytest.warns(UserWarning, match="10 of 70 matches repeat another exactly"):
        r = fhgraph.estimate(sc.x1[i], sc.x2[i], sc.labels[i], method=method, parameterization=parameterization)
    assert_finite(r)
    assert r.status in (Status.CONVERGED, Status.LINEAR)
    assert epipolar_error(r.F, sc.x1_true, sc.x2_true) < 3.0


@pytest.mark.parametrize("sigma", [0.0, 1.0])
@pytest.mark.parametrize("method,parameterization", ALL)
def test_duplicated_data_set_gives_the_same_estimate_and_twice_the_cost(method, parameterization, sigma):
    sc = simulate(2, sigma=sigma, rng=3)
    r0 = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=method, parameterization=parameterization)
    with pytest.warns(UserWarning, match="60 of 120 matches repeat another exactly"):
        r = fhgraph.estimate(np.r_[sc.x1, sc.x1], np.r_[sc.x2, sc.x2], np.r_[sc.labels, sc.labels], method=method,
                             parameterization=parameterization)
    assert_finite(r)
    np.testing.assert_allclose(r.F, r0.F, atol=1e-8)
    for k in r0.H:
        np.testing.assert_allclose(r.H[k], r0.H[k], atol=1e-8)
    if sigma:
        assert r.final_cost == pytest.approx(2.0 * r0.final_cost, rel=1e-9)
        np.testing.assert_allclose(r.residuals, np.r_[r0.residuals, r0.residuals], rtol=1e-6, atol=1e-9)
    else:
        assert epipolar_error(r.F, sc.x1_true, sc.x2_true) < 1e-8 and h_error(r, sc) < 1e-8


@pytest.mark.parametrize("method", ["joint", "separate", "linear"])
def test_fewer_than_8_distinct_matches_without_plane_is_an_error(method):
    sc = simulate(0, sigma=0.0, off_plane_points=7, rng=3)
    i = np.r_[np.arange(7), 0]
    with pytest.raises(ValueError, match="8"):
        fhgraph.estimate(sc.x1[i], sc.x2[i], np.full(8, -1), method=method)


@pytest.mark.parametrize("case", ["one-match-10-times", "one-pixel-in-view-1"])
@pytest.mark.parametrize("method", ["joint", "separate", "linear"])
def test_matches_that_cannot_determine_F_raise_degenerate_error(method, case):
    if case == "one-match-10-times":
        x1, x2 = np.tile([[10.0, 20.0]], (10, 1)), np.tile([[12.0, 18.0]], (10, 1))
    else:
        x1, x2 = np.zeros((10, 2)), np.random.default_rng(0).normal(size=(10, 2)) * 100
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(DegenerateError):
            fhgraph.estimate(x1, x2, np.full(10, -1), method=method)


def test_match_mapped_exactly_by_the_initial_homography_does_not_crash():
    # a point off the plane that did not move is mapped exactly by the warm start H = I: its
    # parallax is zero there, which must neither raise nor warn; the warm start must reach the
    # minimum that the default start reaches
    sc = simulate(1, sigma=0.0, off_plane_points=3, rng=1)
    x2 = sc.x2.copy()
    still = np.flatnonzero(sc.labels < 0)[0]
    x2[still] = sc.x1[still]  # a point that did not move: x2 = I x1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = fhgraph.estimate(sc.x1, x2, sc.labels, initial={"H": {0: np.eye(3)}})
        r0 = fhgraph.estimate(sc.x1, x2, sc.labels)
    assert_finite(r)
    assert r.status is fhgraph.Status.CONVERGED
    assert r.initial_cost > r.final_cost
    assert r.final_cost == pytest.approx(r0.final_cost, rel=1e-8)
    np.testing.assert_allclose(r.F, r0.F, atol=1e-8)
    np.testing.assert_allclose(r.H[0], r0.H[0], atol=1e-8)


# -- too few points -------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [1, 5, 7])
@pytest.mark.parametrize("method", ["joint", "separate", "linear"])
def test_fewer_than_8_points_and_no_plane_is_a_value_error(method, n):
    sc = simulate(0, sigma=0.0, off_plane_points=8, rng=1)
    with pytest.raises(ValueError) as exc:
        fhgraph.estimate(sc.x1[:n], sc.x2[:n], np.full(n, -1), method=method)
    assert not isinstance(exc.value, DegenerateError)
    assert str(exc.value) == (f"x1, x2: {n} point(s) on no plane; F needs at least 8 points when no plane is "
                              "labelled")


@pytest.mark.parametrize("n_on", [1, 3])
@pytest.mark.parametrize("method", ["joint", "separate", "linear"])
def test_plane_with_fewer_than_4_points_is_a_value_error_naming_it(method, n_on):
    sc = simulate(2, sigma=0.0, rng=2)
    labels = relabel(sc.labels, 1, 5)
    labels[np.flatnonzero(labels == 5)[n_on:]] = -1
    with pytest.raises(ValueError) as exc:
        fhgraph.estimate(sc.x1, sc.x2, labels, method=method)
    assert str(exc.value) == f"labels: plane 5 has {n_on} point(s); a plane needs at least 4 points"


def test_estimate_homography_with_3_points_is_a_value_error():
    sc = simulate(1, sigma=0.0, rng=2)
    with pytest.raises(ValueError) as exc:
        fhgraph.estimate_homography(sc.x1[:3], sc.x2[:3])
    assert str(exc.value) == "x1, x2: a homography needs at least 4 point matches, got 3"


# -- near-degenerate: the points off the plane lie (almost) on it ---------------------------------
@pytest.mark.parametrize("eps", [0.0, 1e-6])
@pytest.mark.parametrize("n_off", [2, 20])
@pytest.mark.parametrize("method,parameterization", ALL)
def test_other_points_within_a_micro_pixel_of_the_plane(method, parameterization, n_off, eps):
    """Not documented either way: a DegenerateError or a finite result with a status are accepted.
    fhgraph currently returns a finite result (status converged or linear) whose F is arbitrary: F is
    not determined by such data."""
    sc = simulate(1, sigma=0.0, off_plane_points=n_off, rng=0)
    off = sc.labels < 0
    y = to_homogeneous(sc.x1_true[off]) @ sc.H[0].T
    x2 = sc.x2_true.copy()
    x2[off] = y[:, :2] / y[:, 2:] + eps * np.random.default_rng(1).standard_normal((n_off, 2))
    try:
        r = fhgraph.estimate(sc.x1_true, x2, sc.labels, method=method, parameterization=parameterization)
    except DegenerateError as exc:
        assert "plane 0" in str(exc)
    else:
        assert_finite(r)
        m = sc.labels == 0
        assert transfer_error(r.H[0], sc.x1_true[m], sc.x2_true[m]) < 1e-6  # H is still determined


# -- noisy planar or pure-rotation data labelled as off-plane (issue 14, item 2) -------------------
PLANAR_MESSAGE = "the matches fit one homography as well as F: all points on one plane, or a pure rotation"


def _rotation_pair(seed, sigma, n=100):
    rng = np.random.default_rng(seed)
    sc = simulate(1, sigma=0.0, points_per_plane=n // 2, off_plane_points=n - n // 2, rng=rng)
    f = np.linalg.norm(sc.P1[0, :3])
    K = np.diag([f, f, 1.0])
    c, s = np.cos(0.15), np.sin(0.15)
    P2 = K @ np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) @ np.linalg.inv(K) @ sc.P1  # same centre
    return (sc.x1_true + sigma * rng.standard_normal((n, 2)), project(P2, sc.X) + sigma * rng.standard_normal((n, 2)))


@pytest.mark.parametrize("method,parameterization", ALL)
@pytest.mark.parametrize("sigma", [0.5, 2.0])
def test_noisy_planar_points_labelled_off_plane_raise(method, parameterization, sigma):
    sc = simulate(1, sigma=sigma, points_per_plane=100, off_plane_points=0, rng=4)
    with pytest.raises(DegenerateError) as exc:
        fhgraph.estimate(sc.x1, sc.x2, -np.ones(100, int), method=method, parameterization=parameterization,
                         sigma=sigma)
    assert str(exc.value).startswith(PLANAR_MESSAGE)


@pytest.mark.parametrize("sigma", [0.5, 2.0])
def test_noisy_pure_rotation_raises(sigma):
    x1, x2 = _rotation_pair(5, sigma)
    for labels in (-np.ones(100, int), np.r_[np.zeros(50, int), -np.ones(50, int)]):
        with pytest.raises(DegenerateError) as exc:
            fhgraph.estimate(x1, x2, labels, sigma=sigma)
        assert str(exc.value).startswith(PLANAR_MESSAGE)


def test_noisy_planar_points_raise_with_estimated_sigma_and_with_a_robust_loss():
    sc = simulate(1, sigma=1.0, points_per_plane=200, off_plane_points=0, rng=4)
    for kw in ({"sigma": "estimate"}, {"robust": fhgraph.RobustLoss("huber", 2.0)}):
        with pytest.raises(DegenerateError, match=PLANAR_MESSAGE):
            fhgraph.estimate(sc.x1, sc.x2, -np.ones(200, int), **kw)
