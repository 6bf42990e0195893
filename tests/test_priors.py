import numpy as np
import pytest

import fhgraph
from fhgraph.metrics import transfer_error
from fhgraph.simulate import simulate


@pytest.fixture(scope="module")
def scene():
    return simulate(2, sigma=1.0, points_per_plane=30, off_plane_points=30, rng=1)


def pix(e):
    return e[:2] / e[2]


def test_two_equal_sources_halve_the_epipole_variance(scene):
    r0 = fhgraph.estimate(scene.x1, scene.x2, scene.labels)
    C0 = r0.covariance_e2()
    r1 = fhgraph.estimate(scene.x1, scene.x2, scene.labels,
                          priors=[fhgraph.EpipolePrior(e2=pix(r0.e2), cov=C0)])
    np.testing.assert_allclose(r1.covariance_e2(), C0 / 2, rtol=1e-3)
    np.testing.assert_allclose(pix(r1.e2), pix(r0.e2), atol=1e-3)
    assert r1.prior_cost < 1e-6


def test_homogeneous_prior_halves_the_tangent_covariance(scene):
    r0 = fhgraph.estimate(scene.x1, scene.x2, scene.labels)
    C0 = r0.covariance_e2(homogeneous=True)
    r1 = fhgraph.estimate(scene.x1, scene.x2, scene.labels, priors=[fhgraph.EpipolePrior(e2=r0.e2, cov=C0)])
    np.testing.assert_allclose(r1.covariance_e2(homogeneous=True), C0 / 2, rtol=1e-3)


def test_tight_correct_prior_pulls_the_estimate_onto_it(scene):
    e_true = np.linalg.svd(scene.F)[0][:, 2]
    r0 = fhgraph.estimate(scene.x1, scene.x2, scene.labels)
    r1 = fhgraph.estimate(scene.x1, scene.x2, scene.labels,
                          priors=[fhgraph.EpipolePrior(e2=pix(e_true), cov=1e-4 * np.eye(2))])
    assert np.linalg.norm(pix(r1.e2) - pix(e_true)) < 0.05
    assert np.linalg.norm(pix(r0.e2) - pix(e_true)) > 1.0
    assert np.trace(r1.covariance_e2()) < 1e-3 * np.trace(r0.covariance_e2())
    assert r1.prior_cost > 0 and r1.final_cost > r0.final_cost


@pytest.mark.parametrize("method", ["joint", "separate"])
def test_homography_prior_pulls_H(scene, method):
    m = scene.labels == 0
    r0 = fhgraph.estimate(scene.x1, scene.x2, scene.labels, method=method)
    r1 = fhgraph.estimate(scene.x1, scene.x2, scene.labels, method=method,
                          priors=[fhgraph.HomographyPrior(plane=0, H=scene.H[0], sigma=0.01)])
    e0 = transfer_error(r0.H[0], scene.x1_true[m], scene.x2_true[m])
    e1 = transfer_error(r1.H[0], scene.x1_true[m], scene.x2_true[m])
    assert e1 < 0.05 < e0
    assert np.trace(r1.covariance_H(0)) < 1e-2 * np.trace(r0.covariance_H(0))


def test_prior_factors_have_correct_jacobians(scene):
    from fhgraph.testing import max_jacobian_error

    r = fhgraph.estimate(scene.x1, scene.x2, scene.labels)
    problem = r._state.problem
    values = problem.values(r._state.params)
    for prior in (fhgraph.EpipolePrior(e2=pix(r.e2) + 3.0, cov=np.eye(2)),
                  fhgraph.EpipolePrior(e2=r.e2 + 0.01, cov=np.eye(2) * 1e-4),
                  fhgraph.HomographyPrior(plane=1, H=scene.H[1], sigma=0.5)):
        for f in prior.factors(problem):
            assert max_jacobian_error(f, values) < 1e-6


def test_bad_priors(scene):
    with pytest.raises(ValueError, match="cov: expected a symmetric positive definite"):
        fhgraph.EpipolePrior(e2=[1.0, 2.0], cov=-np.eye(2))
    with pytest.raises(ValueError, match="e2: expected a finite"):
        fhgraph.EpipolePrior(e2=[1.0, 2.0, 3.0, 4.0], cov=np.eye(2))
    with pytest.raises(ValueError, match="sigma: expected a positive number of pixels"):
        fhgraph.HomographyPrior(plane=0, H=np.eye(3), sigma=0)
    with pytest.raises(ValueError, match="HomographyPrior: plane 5 is not among the labelled planes"):
        fhgraph.estimate(scene.x1, scene.x2, scene.labels, priors=[fhgraph.HomographyPrior(plane=5, H=np.eye(3), sigma=1)])
    with pytest.raises(TypeError, match="priors: expected fhgraph prior objects"):
        fhgraph.estimate(scene.x1, scene.x2, scene.labels, priors=[np.eye(3)])


@pytest.mark.parametrize("method,parameterization", [("joint", "reduced"), ("joint", "full"), ("separate", "reduced")])
def test_swapped_prior_factors_have_correct_jacobians(method, parameterization):
    """The priors of a pair stored with its views exchanged (on e1, on H^-1) against central differences."""
    from fhgraph.testing import max_jacobian_error

    sc = simulate(2, sigma=1.0, rng=3)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=method, parameterization=parameterization)
    problem, params = r._state.problem, r._state.params
    values = problem.values(params)
    for prior in (fhgraph.EpipolePrior([10.0, 20.0], np.eye(2)).swapped(),
                  fhgraph.EpipolePrior([1.0, 2.0, 0.01], 1e-4 * np.eye(2)).swapped(),
                  fhgraph.HomographyPrior(0, np.linalg.inv(sc.H[0]), 1.0).swapped()):
        (f,) = prior.factors(problem)
        assert max_jacobian_error(f, values) < 1e-7
        assert prior.swapped().swapped() == prior  # the round trip is the same prior
