import gtsam
import numpy as np
import pytest

import fhgraph
from fhgraph.graph import factors as fac
from fhgraph.graph import links
from fhgraph.graph.keys import Keys
from fhgraph.graph.models import JointFull, JointReduced, Separate
from fhgraph.geometry.sampson import EpipolarTerm, HomographyTerm, HomographyTerms
from fhgraph.simulate import simulate
from fhgraph.testing import max_jacobian_error


def values(rng, parameterization, n_planes=2, free=False):
    keys = Keys(3)
    v = gtsam.Values()
    v.insert(keys.e, gtsam.Unit3(rng.normal(size=3)))
    if parameterization == "full":
        v.insert(keys.A, rng.normal(size=9))
    else:
        v.insert(keys.R, rng.normal(size=6))
    for k in range(n_planes):
        v.insert(keys.v(k), rng.normal(size=3))
        if free:
            v.insert(keys.h(k), rng.normal(size=9) + np.eye(3).ravel())
    return keys, v


def epipolar(model, x1, x2, sigma, weights=None):
    return fac.epipolar_factor(model, EpipolarTerm(x1, x2), sigma, weights)


def joint(keys, parameterization, j, n_planes=3):
    """A joint model (reduced or full) on ``keys`` with zero row j."""
    return (JointFull if parameterization == "full" else JointReduced)(keys, n_planes, j)


def plane(model, k, x1, x2, sigma, weights=None):
    """The factor of plane position k alone."""
    return fac.homography_factors(model, HomographyTerms([x1], [x2]), [k], [sigma], [weights])[0]


def free(keys, k, x1, x2, sigma, weights=None):
    """The factor of the free homography h_k (a separate estimate's plane)."""
    return fac.homography_factor(Separate(keys, k + 1), k, HomographyTerm(x1, x2), sigma, weights)


@pytest.mark.parametrize("parameterization", ["reduced", "full"])
@pytest.mark.parametrize("j", [0, 2])
def test_every_data_factor_jacobian_matches_central_differences(rng, parameterization, j):
    keys, v = values(rng, parameterization, free=True)
    model = joint(keys, parameterization, j)
    x1, x2 = rng.normal(size=(15, 2)), rng.normal(size=(15, 2))
    w = rng.uniform(0.2, 1.0, 15)
    factors = [
        epipolar(model, x1, x2, 0.3),
        epipolar(model, x1, x2, 0.3, weights=w),
        plane(model, 1, x1, x2, 0.3),
        plane(model, 0, x1, x2, 0.3, weights=w),
        free(keys, 1, x1, x2, 0.3),
    ]
    for f in factors:
        assert max_jacobian_error(f, v) < 1e-7


@pytest.mark.parametrize("parameterization", ["reduced", "full"])
def test_whitened_plane_factors_match_central_differences_and_scalar_weights(rng, parameterization):
    """Per-point 2x2 whitening of the homography rows (the noise model's anisotropic hook): its
    Jacobians are right, and W_i = c_i I gives exactly the factor weighted by c_i."""
    keys, v = values(rng, parameterization, free=True)
    model = joint(keys, parameterization, 0)
    x1, x2 = rng.normal(size=(12, 2)), rng.normal(size=(12, 2))
    W = rng.normal(size=(12, 2, 2)) + 2 * np.eye(2)
    for f in (plane(model, 1, x1, x2, 0.3, W), free(keys, 1, x1, x2, 0.3, W)):
        assert max_jacobian_error(f, v) < 1e-7
    c = rng.uniform(0.2, 1.0, 12)
    for whitened, weighted in ((plane(model, 0, x1, x2, 0.3, c[:, None, None] * np.eye(2)), plane(model, 0, x1, x2, 0.3, c)),
                               (free(keys, 1, x1, x2, 0.3, c[:, None, None] * np.eye(2)), free(keys, 1, x1, x2, 0.3, c))):
        assert whitened.error(v) == pytest.approx(weighted.error(v), rel=1e-12)
        np.testing.assert_allclose(whitened.linearize(v).jacobian()[0], weighted.linearize(v).jacobian()[0],
                                   rtol=1e-12, atol=1e-12)
    # a rotation mixes the two rows without changing the cost; a plain W changes it
    t = rng.uniform(0, np.pi, 12)
    Q = np.stack([np.stack([np.cos(t), -np.sin(t)], -1), np.stack([np.sin(t), np.cos(t)], -1)], 1)
    assert plane(model, 0, x1, x2, 0.3, Q).error(v) == pytest.approx(plane(model, 0, x1, x2, 0.3).error(v), rel=1e-12)
    assert plane(model, 0, x1, x2, 0.3, W).error(v) != pytest.approx(plane(model, 0, x1, x2, 0.3).error(v), rel=1e-3)


def _check_linear_gauge(f, v, C_by_key, d, sigma):
    """A linear gauge factor: its error is 0.5 |(sum C theta - d) / sigma|^2 and its linearization is
    C / sigma with the residual on the right-hand side, at any values (the prior is linear)."""
    r = sum(C @ v.atVector(k) for k, C in C_by_key) - d
    assert f.error(v) == pytest.approx(0.5 * np.sum((r / sigma) ** 2), rel=1e-12)
    A, b = f.linearize(v).jacobian()
    order = list(f.keys())
    C_full = np.hstack([dict(C_by_key)[k] for k in order]) / sigma
    np.testing.assert_allclose(A, C_full, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(b, -r / sigma, rtol=1e-10, atol=1e-12)


def test_gauge_factors_are_the_linear_priors_they_state(rng):
    keys, v = values(rng, "reduced", n_planes=2)
    R0, v0 = rng.normal(size=6), [rng.normal(size=3), rng.normal(size=3)]
    f = fac.reduced_gauge(keys, R0, v0, 0.1)  # default: R alone, GTSAM's own linear factor
    assert isinstance(f, gtsam.LinearContainerFactor)
    c = R0 / np.linalg.norm(R0)
    _check_linear_gauge(f, v, [(keys.R, c[None])], np.array([c @ R0]), 0.1)
    for n in (2, 3):  # a direction over every variable: GTSAM's factor on 3 variables, a CustomFactor on 4
        keys, v = values(rng, "reduced", n_planes=n)
        v0 = [rng.normal(size=3) for _ in range(n)]
        c = rng.normal(size=6 + 3 * n)
        f = fac.reduced_gauge(keys, R0, v0, 0.1, direction=c)
        assert isinstance(f, gtsam.CustomFactor) == (n == 3)
        blocks = [(keys.R, c[None, :6])] + [(keys.v(k), c[None, 6 + 3 * k:9 + 3 * k]) for k in range(n)]
        _check_linear_gauge(f, v, blocks, np.array([c @ np.concatenate([R0] + v0)]), 0.1)
    keys, v = values(rng, "full", n_planes=1)
    e0 = rng.normal(size=3)
    e0 /= np.linalg.norm(e0)
    A0 = rng.normal(size=9)
    f = fac.full_gauge(keys, e0, A0, 0.1)
    C = np.vstack([np.kron(e0[None], np.eye(3)), A0 / np.linalg.norm(A0)])
    _check_linear_gauge(f, v, [(keys.A, C)], C @ A0, 0.1)


def test_jacobian_checker_detects_a_wrong_jacobian(rng):
    """The checker itself can fail: a factor whose Jacobian is off by a factor 2."""
    keys, v = values(rng, "reduced", n_planes=0)

    def bad(this, vals, H):
        x = vals.atVector(keys.R)
        if H is not None:
            H[0] = 2.0 * np.eye(6)
        return x

    f = gtsam.CustomFactor(gtsam.noiseModel.Unit.Create(6), [keys.R], bad)
    assert max_jacobian_error(f, v) > 0.1


@pytest.mark.parametrize("parameterization", ["reduced", "full"])
def test_plane_factors_sharing_one_evaluation_are_each_plane_alone(rng, parameterization, monkeypatch):
    """The factors of one homography_factors call share a stacked evaluation of all planes; each must
    still give exactly its own plane's error and linearization, whatever the order of calls and
    whichever other variables changed in between (a factor whose v_k alone changed must not reuse
    the stored pass), with planes above and below the size that uses precomputed maps."""
    monkeypatch.setattr("fhgraph.geometry.sampson.PRECOMPUTE_MAX_POINTS", 12)
    keys, v = values(rng, parameterization, n_planes=3)
    model = joint(keys, parameterization, 1)
    pts = [(rng.normal(size=(n, 2)), rng.normal(size=(n, 2))) for n in (7, 15, 5)]
    w = [None, rng.uniform(0.2, 1.0, 15), rng.uniform(0.2, 1.0, 5)]
    shared = fac.homography_factors(model, HomographyTerms([a for a, _ in pts], [b for _, b in pts]), [0, 1, 2],
                                    [0.3] * 3, w)
    alone = [plane(model, k, a, b, 0.3, w[k]) for k, (a, b) in enumerate(pts)]
    vals = [v]
    for k in (1, 2, 0):  # values that differ from the previous ones in one plane's v_k only
        u = gtsam.Values(vals[-1])
        u.update(keys.v(k), vals[-1].atVector(keys.v(k)) + rng.normal(size=3))
        vals.append(u)
    calls = [(k, i) for i in range(len(vals)) for k in (2, 0, 1)] + [(1, 0), (0, 3), (2, 1), (1, 3), (0, 0)]
    for k, i in calls:
        assert shared[k].error(vals[i]) == pytest.approx(alone[k].error(vals[i]), rel=1e-13)
        A, b = shared[k].linearize(vals[i]).jacobian()
        A0, b0 = alone[k].linearize(vals[i]).jacobian()
        np.testing.assert_allclose(A, A0, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(b, b0, rtol=1e-12, atol=1e-12)
    for f in shared:
        assert max_jacobian_error(f, vals[-1]) < 1e-7


def test_residuals_are_whitened_by_sigma(rng):
    keys, v = values(rng, "reduced", n_planes=1)
    model = joint(keys, "reduced", 2)
    x1, x2 = rng.normal(size=(10, 2)), rng.normal(size=(10, 2))
    a = plane(model, 0, x1, x2, 1.0).error(v)
    b = plane(model, 0, x1, x2, 0.5).error(v)
    assert b == pytest.approx(4 * a, rel=1e-12)


def test_keys_are_distinct_across_pairs_and_planes():
    k0, k1 = Keys(0), Keys(1)
    ks = [k0.e, k0.R, k0.A, k0.v(0), k0.v(1), k0.h(0), k1.e, k1.R, k1.v(0), k1.h(0)]
    assert len(set(ks)) == len(ks)


def _information(f, v):
    """The Gram matrix of [A | b] of a factor's linearization: what LM and Marginals use of it."""
    A, b = f.linearize(v).jacobian()
    M = np.column_stack([A, b])
    return M.T @ M


@pytest.mark.parametrize("parameterization", ["reduced", "full"])
def test_compressed_factors_are_the_same_least_squares_problem(rng, parameterization, monkeypatch):
    """Above COMPRESS_MIN_ROWS a data factor hands GTSAM a square system instead of its rows: the same
    error, and the same normal equations, right-hand side and linearized cost at every linearization."""
    keys, v = values(rng, parameterization, free=True)
    model = joint(keys, parameterization, 1)
    x1, x2 = rng.normal(size=(40, 2)), rng.normal(size=(40, 2))
    w = rng.uniform(0.2, 1.0, 40)
    builders = [
        lambda: epipolar(model, x1, x2, 0.3),
        lambda: epipolar(model, x1, x2, 0.3, weights=w),
        lambda: plane(model, 1, x1, x2, 0.3),
        lambda: plane(model, 0, x1, x2, 0.3, weights=w),
        lambda: free(keys, 1, x1, x2, 0.3),
    ]
    for build in builders:
        monkeypatch.setattr(fac, "COMPRESS_MIN_ROWS", 10**9)
        rows = build()
        monkeypatch.setattr(fac, "COMPRESS_MIN_ROWS", 0)
        square = build()
        assert square.dim() == sum(2 if k == keys.e else len(v.atVector(k)) for k in square.keys()) + 1
        assert square.dim() < rows.dim()
        assert square.error(v) == pytest.approx(rows.error(v), rel=1e-12)
        Ga, Gb = _information(rows, v), _information(square, v)
        np.testing.assert_allclose(Gb, Ga, rtol=1e-9, atol=1e-9 * np.abs(Ga).max())


def test_estimate_with_compressed_factors_is_the_same_estimate(monkeypatch):
    sc = simulate(3, points_per_plane=60, off_plane_points=60, sigma=1.0, rng=12)
    a = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    monkeypatch.setattr(fac, "COMPRESS_MIN_ROWS", 50)  # every data factor of this scene compressed
    b = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    assert b._state.problem.graph().at(0).dim() == 9  # e (2) + R (6) + 1
    assert b.iterations == a.iterations
    np.testing.assert_allclose(b.F, a.F, atol=1e-10)
    for k in a.H:
        np.testing.assert_allclose(b.H[k], a.H[k], atol=1e-10)
    assert b.final_cost == pytest.approx(a.final_cost, rel=1e-10)
    C = a.covariance_F()
    np.testing.assert_allclose(b.covariance_F(), C, rtol=1e-6, atol=1e-12 * np.abs(C).max())
    np.testing.assert_allclose(b.covariance_transfer(1, sc.x1[:3]), a.covariance_transfer(1, sc.x1[:3]), rtol=1e-6)


def _pair_values(rng, v, pair, parameterization, n_planes=2):
    keys = Keys(pair)
    v.insert(keys.e, gtsam.Unit3(rng.normal(size=3)))
    v.insert(keys.A if parameterization == "full" else keys.R, rng.normal(size=9 if parameterization == "full" else 6))
    for k in range(n_planes):
        v.insert(keys.v(k), rng.normal(size=3))
    return keys


def _similarity(rng):
    s, c = rng.uniform(0.5, 2.0), rng.normal(size=2)
    return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1.0]])


@pytest.mark.parametrize("parameterization", ["reduced", "full"])
def test_link_factor_jacobians_match_central_differences(rng, parameterization):
    """The ViewGraph's links: homography composition (H_ik x against H_jk H_ij x) and epipolar
    transfer ((F_ik x_i) x (F_jk x_j) against x_k, whitened), through each pair's pixel model."""
    v = gtsam.Values()
    pms = []
    for pair, j in ((0, 2), (1, 0), (2, 1)):
        keys = _pair_values(rng, v, pair, parameterization)
        pms.append(links.PixelModel(joint(keys, parameterization, j), _similarity(rng), _similarity(rng)))
    pm_ij, pm_jk, pm_ik = pms
    x = rng.normal(size=(6, 2))
    f = links.homography_composition_factor(pm_ij, 0, pm_jk, 1, pm_ik, 0, x, 0.7)
    assert len(f.keys()) == 9 and max_jacobian_error(f, v) < 1e-6
    xi, xj, xk = rng.normal(size=(3, 5, 2))
    W = np.linalg.cholesky(np.linalg.inv(np.eye(2) + 0.3 * np.eye(2)))[None].repeat(5, axis=0)
    for weights in (None, W):
        f = links.epipolar_transfer_factor(pm_ik, pm_jk, xi, xj, xk, 0.7, weights)
        assert len(f.keys()) == 4 and max_jacobian_error(f, v) < 1e-6
