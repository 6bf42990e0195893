import numpy as np
import pytest

from fhgraph.geometry import common_scale_transforms, to_homogeneous
from fhgraph.geometry.sampson import (
    EpipolarTerm,
    HomographyTerm,
    epipolar_residuals,
    homography_residuals,
    sampson_F,
    sampson_H,
)
from fhgraph.testing import matrix_central_difference


def test_epipolar_jacobian_matches_central_differences(rng):
    F = rng.normal(size=(3, 3))
    x1, x2 = rng.normal(size=(20, 2)), rng.normal(size=(20, 2))
    _, J = epipolar_residuals(F, x1, x2, jacobian=True)
    Jn = matrix_central_difference(lambda M: epipolar_residuals(M, x1, x2), F)
    np.testing.assert_allclose(J, Jn, rtol=1e-6, atol=1e-7)


def test_homography_jacobian_matches_central_differences(rng):
    H = rng.normal(size=(3, 3)) + 3 * np.eye(3)
    x1, x2 = rng.normal(size=(20, 2)), rng.normal(size=(20, 2))
    _, J = homography_residuals(H, x1, x2, jacobian=True)
    Jn = matrix_central_difference(lambda M: homography_residuals(M, x1, x2), H)
    np.testing.assert_allclose(J, Jn, rtol=1e-6, atol=1e-7)


def _term_jacobian(term, M):
    r, J = term.linearize(M)
    return (r, J.T) if J.ndim == 2 else (r.T, J.transpose(2, 0, 1))  # to the functions' layout


@pytest.mark.parametrize("precompute", [True, False])
@pytest.mark.parametrize("kind", ["F", "H"])
def test_terms_match_central_differences_with_and_without_precomputed_maps(rng, kind, precompute):
    """Both evaluation paths of the factors' terms: residuals and Jacobians against central differences,
    and evaluations at other matrices in between must not leak into the result (the reuse cache)."""
    M = rng.normal(size=(3, 3)) + (3 * np.eye(3) if kind == "H" else 0)
    x1, x2 = rng.normal(size=(25, 2)), rng.normal(size=(25, 2))
    Term, fun = (EpipolarTerm, epipolar_residuals) if kind == "F" else (HomographyTerm, homography_residuals)
    term = Term(x1, x2, precompute=precompute)
    other = M + rng.normal(size=(3, 3))
    term.residuals(other)
    r, J = _term_jacobian(term, M)
    np.testing.assert_allclose(r, fun(M, x1, x2), rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(J, matrix_central_difference(lambda A: fun(A, x1, x2), M), rtol=1e-6, atol=1e-7)
    term.residuals(M)  # a cached residual at M, then the Jacobian at another matrix
    r2, J2 = _term_jacobian(term, other)
    np.testing.assert_allclose(J2, matrix_central_difference(lambda A: fun(A, x1, x2), other), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(term.residuals(other).T, fun(other, x1, x2), rtol=1e-12, atol=1e-13)


def test_epipolar_sampson_is_eq14(rng):
    F = rng.normal(size=(3, 3))
    x1, x2 = rng.normal(size=(5, 2)), rng.normal(size=(5, 2))
    for a, b, s in zip(x1, x2, sampson_F(F, x1, x2)):
        p, q = np.append(a, 1), np.append(b, 1)
        l2, l1 = F @ p, F.T @ q
        assert s == pytest.approx((q @ F @ p) ** 2 / (l2[0] ** 2 + l2[1] ** 2 + l1[0] ** 2 + l1[1] ** 2), rel=1e-12)


def test_homography_sampson_is_eq15_with_numerical_J(rng):
    """eps^T (J J^T)^-1 eps with J differenced numerically: an independent route to (15)."""
    H = rng.normal(size=(3, 3)) + 3 * np.eye(3)
    x1, x2 = rng.normal(size=(6, 2)), rng.normal(size=(6, 2))

    def eps(c):
        p, q = np.append(c[:2], 1), np.append(c[2:], 1)
        Sx = np.array([[0, -1, q[1]], [1, 0, -q[0]]])  # first two rows of [x2]_x
        return Sx @ H @ p

    for a, b, s in zip(x1, x2, sampson_H(H, x1, x2)):
        c = np.concatenate([a, b])
        J = np.column_stack([(eps(c + d) - eps(c - d)) / 2e-6 for d in 1e-6 * np.eye(4)])
        e = eps(c)
        assert s == pytest.approx(e @ np.linalg.solve(J @ J.T, e), rel=1e-7)


def test_common_scale_normalization_scales_sampson_by_s_squared(rng):
    F = rng.normal(size=(3, 3))
    H = rng.normal(size=(3, 3)) + 3 * np.eye(3)
    x1, x2 = 100 * rng.normal(size=(30, 2)) + 300, 80 * rng.normal(size=(30, 2)) + 200
    T1, T2, s = common_scale_transforms(x1, x2)
    y1, y2 = (to_homogeneous(x1) @ T1.T)[:, :2], (to_homogeneous(x2) @ T2.T)[:, :2]
    Fn = np.linalg.inv(T2).T @ F @ np.linalg.inv(T1)
    Hn = T2 @ H @ np.linalg.inv(T1)
    np.testing.assert_allclose(sampson_F(Fn, y1, y2), s**2 * sampson_F(F, x1, x2), rtol=1e-9)
    np.testing.assert_allclose(sampson_H(Hn, y1, y2), s**2 * sampson_H(H, x1, x2), rtol=1e-9)


def test_different_scales_per_image_change_sampson_ratio(rng):
    """Why the refinement may not use Hartley's per-image scales: the errors stop scaling uniformly."""
    F = rng.normal(size=(3, 3))
    x1, x2 = rng.normal(size=(30, 2)), rng.normal(size=(30, 2))
    S1, S2 = np.diag([2.0, 2.0, 1.0]), np.diag([5.0, 5.0, 1.0])
    Fn = np.linalg.inv(S2).T @ F @ np.linalg.inv(S1)
    ratio = sampson_F(Fn, 2 * x1, 5 * x2) / sampson_F(F, x1, x2)
    assert ratio.max() / ratio.min() > 1.5


def test_sampson_H_batch_rows_are_sampson_H():
    from fhgraph.geometry.sampson import sampson_H_batch

    rng = np.random.default_rng(3)
    x1 = rng.normal(size=(50, 2))
    x2 = x1 + 0.1 * rng.normal(size=(50, 2))
    Hs = np.eye(3) + 0.3 * rng.normal(size=(6, 3, 3))
    E = sampson_H_batch(Hs, x1, x2)
    assert E.shape == (6, 50)
    for H, e in zip(Hs, E):
        np.testing.assert_allclose(e, sampson_H(H, x1, x2), rtol=1e-12)
