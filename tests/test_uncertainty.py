import pickle

import gtsam
import numpy as np
import pytest

import fhgraph
from fhgraph import uncertainty
from fhgraph.simulate import simulate


@pytest.fixture(scope="module")
def mc_scene():
    """2 planes of 50 points, 50 off; its epipole lies about 730 px from the image centre."""
    sc = simulate(2, sigma=0.0, points_per_plane=50, off_plane_points=50, rng=1)
    e = np.linalg.svd(sc.F)[0][:, 2]
    assert np.linalg.norm(e[:2] / e[2]) < 1000
    return sc


@pytest.mark.parametrize("method", ["joint", "separate"])
def test_monte_carlo_matches_predicted_covariance(mc_scene, method):
    sc = mc_scene
    e = np.linalg.svd(sc.F)[0][:, 2]
    p_true = e[:2] / e[2]
    m = sc.labels == 0
    xq, yq = sc.x1_true[m][:3], sc.x2_true[m][:3]
    rng = np.random.default_rng(2024)
    de, nees_e, C_e, dt, nees_t, C_t = [], [], [], [], [], []
    for _ in range(200):
        s = sc.with_noise(1.0, rng)
        r = fhgraph.estimate(s.x1, s.x2, s.labels, method=method)
        d = r.e2[:2] / r.e2[2] - p_true
        C = r.covariance_e2()
        de.append(d)
        C_e.append(C)
        nees_e.append(d @ np.linalg.solve(C, d))
        y = np.column_stack([xq, np.ones(3)]) @ r.H[0].T
        d = y[:, :2] / y[:, 2:] - yq
        C = r.covariance_transfer(0, xq)
        dt.append(d)
        C_t.append(C)
        nees_t.append(np.mean([d[i] @ np.linalg.solve(C[i], d[i]) for i in range(3)]))
    ratio_e = np.trace(np.cov(np.array(de).T)) / np.trace(np.mean(C_e, axis=0))
    dt, C_t = np.array(dt), np.array(C_t)
    ratio_t = [np.trace(np.cov(dt[:, i].T)) / np.trace(C_t[:, i].mean(axis=0)) for i in range(3)]
    assert 0.8 < ratio_e < 1.25
    assert all(0.8 < r < 1.25 for r in ratio_t)
    assert abs(np.mean(nees_e) / 2 - 1) < 0.2
    assert abs(np.mean(nees_t) / 2 - 1) < 0.2


@pytest.fixture(scope="module")
def results():
    sc = simulate(3, sigma=1.0, rng=41)
    return sc, {p: fhgraph.estimate(sc.x1, sc.x2, sc.labels, parameterization=p) for p in ("reduced", "full")}


def test_covariances_do_not_depend_on_the_gauge_fix(results):
    sc, rs = results
    r = rs["reduced"]
    n_par = 6 + 3 * len(r.H)
    c = np.random.default_rng(0).normal(size=n_par)
    x = sc.x1[:5]
    for other in (dict(gauge_direction=c),):
        np.testing.assert_allclose(uncertainty.covariance_F(r, **other), r.covariance_F(), rtol=1e-6, atol=1e-14)
        np.testing.assert_allclose(uncertainty.covariance_H(r, 1, **other), r.covariance_H(1), rtol=1e-6, atol=1e-14)
        np.testing.assert_allclose(uncertainty.covariance_e2(r, **other), r.covariance_e2(), rtol=1e-6)
        np.testing.assert_allclose(uncertainty.covariance_transfer(r, 2, x, **other), r.covariance_transfer(2, x),
                                   rtol=1e-6)
    # but the raw parameters' covariance does depend on it
    P0, P1 = uncertainty.parameter_covariance(r), uncertainty.parameter_covariance(r, gauge_direction=c)
    assert np.abs(P0 - P1).max() > 1e-3 * np.abs(P0).max()


def test_reduced_and_full_forms_give_the_same_covariances(results):
    sc, rs = results
    a, b = rs["reduced"], rs["full"]
    np.testing.assert_allclose(a.covariance_F(), b.covariance_F(), rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(a.covariance_H(0), b.covariance_H(0), rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(a.covariance_transfer(0, sc.x1[:4]), b.covariance_transfer(0, sc.x1[:4]), rtol=1e-5)


def _rank(C, K):
    """Numerical rank of K C K^T: K conditions pixel-frame entries (an invertible map keeps the rank)."""
    w = np.linalg.eigvalsh(K @ C @ K.T)
    assert w.min() > -1e-10 * w.max()
    return int(np.sum(w > 1e-9 * w.max()))


@pytest.mark.parametrize("method", ["joint", "separate"])
def test_ranks_and_symmetry(results, method):
    sc, _ = results
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=method)
    CF, CH = r.covariance_F(), r.covariance_H(0)
    np.testing.assert_array_equal(CF, CF.T)
    S = np.diag([1 / 256, 1 / 256, 1.0])
    iS = np.linalg.inv(S)
    assert _rank(CF, np.kron(iS.T, iS.T)) == 7 and _rank(CH, np.kron(S, iS.T)) == 8
    # the null directions: the scale of F (vec F itself) and, for F, the rank-2 constraint
    assert np.abs(CF @ r.F.ravel()).max() < 1e-10 * np.abs(CF).max()


def test_covariance_of_F_matches_first_order_propagation_by_finite_differences(results):
    """Independent route: perturb the points, re-estimate, difference F (the estimator's Jacobian)."""
    sc, _ = results
    r0 = fhgraph.estimate(sc.x1, sc.x2, sc.labels, options={"relative_tolerance": 1e-14, "absolute_tolerance": 0})
    z = np.concatenate([sc.x1.ravel(), sc.x2.ravel()])
    n = len(sc.x1)
    h = 1e-5
    cols = []
    for i in range(len(z)):
        zp, zm = z.copy(), z.copy()
        zp[i] += h
        zm[i] -= h
        fp = fhgraph.estimate(zp[:2 * n].reshape(n, 2), zp[2 * n:].reshape(n, 2), sc.labels, initial=r0,
                              options={"relative_tolerance": 1e-14, "absolute_tolerance": 0}).H[0]
        fm = fhgraph.estimate(zm[:2 * n].reshape(n, 2), zm[2 * n:].reshape(n, 2), sc.labels, initial=r0,
                              options={"relative_tolerance": 1e-14, "absolute_tolerance": 0}).H[0]
        cols.append(((fp - fm) / (2 * h)).ravel())
    G = np.column_stack(cols)
    C_fd = G @ G.T  # sigma = 1
    np.testing.assert_allclose(r0.covariance_H(0), C_fd, rtol=0.02, atol=0.02 * np.abs(C_fd).max())


def test_sigma_scales_covariances(results):
    sc, rs = results
    r2 = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=2.0)
    np.testing.assert_allclose(r2.covariance_F(), 4 * rs["reduced"].covariance_F(), rtol=1e-6, atol=1e-15)


@pytest.mark.parametrize("method", ["joint", "separate"])
def test_sigma_estimate(method):
    sc = simulate(3, sigma=1.7, points_per_plane=60, off_plane_points=60, rng=43)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=method, sigma="estimate")
    assert abs(r.sigma / 1.7 - 1) < 0.1
    r1 = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=method, sigma=1.0)
    if method == "joint":
        np.testing.assert_allclose(r.covariance_F(), r.sigma**2 * r1.covariance_F(), rtol=1e-6, atol=1e-15)


def test_epipole_at_infinity_needs_homogeneous_covariance():
    sc = simulate(2, sigma=0.0, motion="sideways", rng=44)  # estimated exactly at infinity
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    with pytest.raises(ValueError, match=r"covariance_e2\(homogeneous=True\)"):
        r.covariance_e2()
    C = r.covariance_e2(homogeneous=True)
    assert C.shape == (2, 2) and np.all(np.linalg.eigvalsh(C) > 0)


def test_homogeneous_and_pixel_epipole_covariances_agree(results):
    """Both describe one uncertainty: map the tangent covariance to pixels and compare."""
    _, rs = results
    r = rs["reduced"]
    Ch = r.covariance_e2(homogeneous=True)
    B = gtsam.Unit3(r.e2).basis()
    u = r.e2
    p = u[:2] / u[2]
    Jd = np.array([[1 / u[2], 0, -p[0] / u[2]], [0, 1 / u[2], -p[1] / u[2]]])
    np.testing.assert_allclose(Jd @ B @ Ch @ B.T @ Jd.T, r.covariance_e2(), rtol=1e-6)


def test_marginals_and_names(results):
    _, rs = results
    m, keys = rs["reduced"].marginals()
    assert set(keys) == {"e", "R", "v[0]", "v[1]", "v[2]"}
    assert m.marginalCovariance(keys["e"]).shape == (2, 2)
    _, keys = rs["full"].marginals()
    assert "A" in keys


def test_linear_has_no_covariance_and_results_pickle(results):
    sc, rs = results
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method="linear")
    with pytest.raises(ValueError, match="method='linear' estimates carry no covariance"):
        r.covariance_F()
    r2 = pickle.loads(pickle.dumps(rs["reduced"]))
    np.testing.assert_allclose(r2.covariance_H(0), rs["reduced"].covariance_H(0))
    with pytest.raises(ValueError, match="plane: expected one of the estimated planes"):
        r2.covariance_H(9)


@pytest.mark.parametrize("relief", [0.0, 0.7])
def test_deletion_statistics_match_refits_without_the_point(relief):
    # the first-order leave-one-out residual and its covariance against the estimate actually refitted
    # without the point (on no plane: chi2_1; on a plane: chi2_2, with its relief in the covariance)
    from fhgraph.geometry import epipolar_residuals, homography_residuals
    from fhgraph.geometry.relief import relief_directions

    sc = simulate(2, sigma=0.5, points_per_plane=20, off_plane_points=15, rng=3)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=0.5, relief=relief)
    stat, dof, cook = uncertainty.deletion_statistics(r, sc.x1, sc.x2, sc.labels)
    assert np.array_equal(dof, np.where(sc.labels < 0, 1, 2))
    stat2, dof2, cook2, lev = uncertainty.deletion_statistics(r, sc.x1, sc.x2, sc.labels, return_leverage=True)
    assert np.array_equal(stat2, stat) and np.array_equal(cook2, cook) and np.all((lev > 0) & (lev < 1))
    for i in list(np.flatnonzero(sc.labels < 0)[:3]) + list(np.flatnonzero(sc.labels >= 0)[:3]):
        m = np.arange(len(sc.x1)) != i
        ri = fhgraph.estimate(sc.x1[m], sc.x2[m], sc.labels[m], sigma=0.5, relief=relief, initial={"F": r.F})
        k = sc.labels[i]
        if k < 0:
            res, J = epipolar_residuals(ri.F, sc.x1[i:i + 1], sc.x2[i:i + 1], jacobian=True)
            V = 0.25 + J @ ri.covariance_F() @ J.T
            # leverage: the fit keeps 1 - h of the leave-one-out residual
            fit = epipolar_residuals(r.F, sc.x1[i:i + 1], sc.x2[i:i + 1])
            assert abs(fit[0] - (1.0 - lev[i]) * res[0]) < 2e-3 * abs(res[0]) + 1e-9
        else:
            res, J = homography_residuals(ri.H[k], sc.x1[i:i + 1], sc.x2[i:i + 1], jacobian=True)
            res, J = res[0], J[0]
            u = relief_directions(ri.F, ri.H[k], sc.x1[i:i + 1], sc.x2[i:i + 1])[0]
            V = 0.25 * np.eye(2) + relief**2 * np.outer(u, u) + J @ ri.covariance_H(k) @ J.T
            # leverage: the largest ratio v^T M v / v^T C v over directions v of the residual plane
            _, J0 = homography_residuals(r.H[k], sc.x1[i:i + 1], sc.x2[i:i + 1], jacobian=True)
            M = J0[0] @ r.covariance_H(k) @ J0[0].T
            u0 = relief_directions(r.F, r.H[k], sc.x1[i:i + 1], sc.x2[i:i + 1])[0]
            C = 0.25 * np.eye(2) + relief**2 * np.outer(u0, u0)
            v = np.stack([np.cos(np.linspace(0, np.pi, 20001)), np.sin(np.linspace(0, np.pi, 20001))])
            ratio = np.einsum("in,ij,jn->n", v, M, v) / np.einsum("in,ij,jn->n", v, C, v)
            assert lev[i] == pytest.approx(ratio.max(), rel=1e-6)
        actual = float(res @ np.linalg.solve(V, res))
        assert stat[i] == pytest.approx(actual, rel=2e-3, abs=1e-4)
        # Cook's distance: the move of F (or H_k) in the metric of its covariance (pseudo-inverse: rank 7 or 8)
        M0, M1, S = (r.F, ri.F, r.covariance_F()) if k < 0 else (r.H[k], ri.H[k], r.covariance_H(k))
        d = (M1 * np.sign(np.sum(M1 * M0)) - M0).ravel()
        assert cook[i] == pytest.approx(float(d @ np.linalg.pinv(S, rcond=1e-10, hermitian=True) @ d), rel=0.05)


def test_deletion_statistics_name_bad_arguments():
    sc = simulate(1, sigma=0.5, points_per_plane=20, off_plane_points=15, rng=3)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=0.5)
    with pytest.raises(ValueError, match="x1 and x2"):
        uncertainty.deletion_statistics(r, sc.x1, sc.x2[:-1], sc.labels)
    with pytest.raises(ValueError, match="labels: expected shape"):
        uncertainty.deletion_statistics(r, sc.x1, sc.x2, sc.labels[:-1])
    with pytest.raises(ValueError, match=r"labels: plane ids \[5\]"):
        uncertainty.deletion_statistics(r, sc.x1, sc.x2, np.where(sc.labels == 0, 5, -1))
    with pytest.raises(ValueError, match="-2"):
        uncertainty.deletion_statistics(r, sc.x1, sc.x2, np.where(sc.labels == 0, 0, -2))
    with pytest.raises(ValueError, match="x1"):
        uncertainty.deletion_statistics(r, np.full_like(sc.x1, np.nan), sc.x2, sc.labels)


def test_a_system_gtsam_finds_indeterminate_in_the_joint_marginal_is_a_degenerate_error():
    # found by benchmarks/fuzz_estimate.py: 13 of 28 matches moved by up to 1e3 px, Tukey at 4 px: gtsam.Marginals
    # is built, then jointMarginalCovariance raised its RuntimeError ("Indeterminate linear system")
    sc = simulate(2, sigma=0.5, points_per_plane=12, off_plane_points=4, motion="sideways", rng=5443)
    rng = np.random.default_rng(5443)
    x2 = sc.x2.copy()
    idx = rng.choice(len(sc.x1), 13, replace=False)
    x2[idx] += rng.uniform(-1e3, 1e3, (13, 2))
    r = fhgraph.estimate(sc.x1, x2, sc.labels, sigma=3.0, robust=fhgraph.RobustLoss("tukey", 4.0),
                         options={"relative_tolerance": 1e-3})
    with pytest.raises(fhgraph.DegenerateError, match="information matrix is singular"):
        r.covariance_F()
