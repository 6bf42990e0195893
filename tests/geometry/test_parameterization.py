import numpy as np
import pytest

from fhgraph.geometry import parameterization as par
from fhgraph.metrics import compatibility
from fhgraph.simulate import simulate


def central(fun, x, eps=1e-7):
    return np.column_stack([(fun(x + d) - fun(x - d)) / (2 * eps) for d in eps * np.eye(len(x))])


@pytest.mark.parametrize("j", [0, 1, 2])
def test_reduced_form_is_compatible_to_machine_precision(rng, j):
    e = rng.normal(size=3)
    R = rng.normal(size=6)
    for _ in range(5):
        v = rng.normal(size=3)
        F, H = par.reduced_F(e, R, j), par.reduced_H(e, R, v, j)
        assert compatibility(H, F) < 1e-13
        np.testing.assert_allclose(F.T @ e, 0, atol=1e-13)


def test_full_form_is_compatible(rng):
    e, A, v = rng.normal(size=3), rng.normal(size=9), rng.normal(size=3)
    assert compatibility(par.full_H(e, A, v), par.full_F(e, A)) < 1e-13


def test_reduced_jacobians_match_central_differences(rng):
    e, R, v, j = rng.normal(size=3), rng.normal(size=6), rng.normal(size=3), 1
    J = par.reduced_jacobians(e, R, [v], j)
    np.testing.assert_allclose(J["dF_de"], central(lambda x: par.reduced_F(x, R, j).ravel(), e), atol=1e-7)
    np.testing.assert_allclose(J["dF_dR"], central(lambda x: par.reduced_F(e, x, j).ravel(), R), atol=1e-7)
    np.testing.assert_allclose(J["dH_de"][0], central(lambda x: par.reduced_H(x, R, v, j).ravel(), e), atol=1e-7)
    np.testing.assert_allclose(J["dH_dR"], central(lambda x: par.reduced_H(e, x, v, j).ravel(), R), atol=1e-7)
    np.testing.assert_allclose(J["dH_dv"][0], central(lambda x: par.reduced_H(e, R, x, j).ravel(), v), atol=1e-7)


def test_full_jacobians_match_central_differences(rng):
    e, A, v = rng.normal(size=3), rng.normal(size=9), rng.normal(size=3)
    J = par.full_jacobians(e, A, [v])
    np.testing.assert_allclose(J["dF_de"], central(lambda x: par.full_F(x, A).ravel(), e), atol=1e-7)
    np.testing.assert_allclose(J["dF_dA"], central(lambda x: par.full_F(e, x).ravel(), A), atol=1e-7)
    np.testing.assert_allclose(J["dH_de"][0], central(lambda x: par.full_H(x, A, v).ravel(), e), atol=1e-7)
    np.testing.assert_allclose(J["dH_dv"][0], central(lambda x: par.full_H(e, A, x).ravel(), v), atol=1e-7)


def same(M, N):
    M, N = M / np.linalg.norm(M), N / np.linalg.norm(N)
    return min(np.abs(M - N).max(), np.abs(M + N).max())


@pytest.mark.parametrize("motion", ["general", "sideways"])
def test_algorithm1_recovers_exact_parameters(motion):
    sc = simulate(3, sigma=0.0, motion=motion, rng=5)
    Hs = [3.0 * sc.H[0], -2.0 * sc.H[1], 0.5 * sc.H[2]]  # arbitrary scales and signs
    e, j, R, vs = par.algorithm1(sc.F, Hs)
    assert j == int(np.argmax(np.abs(e)))
    assert same(par.reduced_F(e, R, j), sc.F) < 1e-12
    for k, v in enumerate(vs):
        assert same(par.reduced_H(e, R, v, j), sc.H[k]) < 1e-12
    if motion == "sideways":
        assert abs(e[2]) < 1e-12 and j != 2  # epipole at infinity: row 2 is never the zero row


def test_reduced_to_full_keeps_F_and_H(rng):
    e = rng.normal(size=3)
    e /= np.linalg.norm(e)
    R, vs, j = rng.normal(size=6), [rng.normal(size=3), rng.normal(size=3)], 0
    A, vbars = par.reduced_to_full(e, R, vs, j)
    np.testing.assert_allclose(par.full_F(e, A), par.reduced_F(e, R, j), atol=1e-13)
    for v, vb in zip(vs, vbars):
        np.testing.assert_allclose(par.full_H(e, A, vb), par.reduced_H(e, R, v, j), atol=1e-13)
    np.testing.assert_allclose(e @ A.reshape(3, 3), 0, atol=1e-13)


def test_fit_v_handles_scale_and_sign(rng):
    e, R, v, j = rng.normal(size=3), rng.normal(size=6), rng.normal(size=3), 2
    H = par.reduced_H(e, R, v, j)
    np.testing.assert_allclose(par.fit_v(e, par.embed_R(R, j), -7.0 * H), v, atol=1e-12)
