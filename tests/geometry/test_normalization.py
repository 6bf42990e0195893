"""fhgraph/geometry/normalization.py: Hartley's transform, the common-scale pair, the 3x3 convention."""

import numpy as np
import pytest

from fhgraph.geometry import (
    common_scale_transforms,
    hartley_transform,
    normalize_matrix,
    normalize_vector,
    to_homogeneous,
)

SQRT2 = np.sqrt(2.0)


def points(seed, n=50, centre=(300.0, -120.0), spread=(80.0, 30.0)):
    rng = np.random.default_rng(seed)
    return np.asarray(centre) + rng.normal(size=(n, 2)) * np.asarray(spread)


def apply(T, x):
    y = to_homogeneous(x) @ T.T
    return y[:, :2] / y[:, 2:]


def mean_distance(x):
    return np.mean(np.linalg.norm(x - x.mean(axis=0), axis=1))


# -- to_homogeneous -----------------------------------------------------------------------------------

@pytest.mark.parametrize("n", [0, 1, 7])
def test_to_homogeneous_appends_a_one(n):
    x = points(n, n=n)
    X = to_homogeneous(x)
    assert X.shape == (n, 3)
    np.testing.assert_array_equal(X[:, :2], x)
    np.testing.assert_array_equal(X[:, 2], np.ones(n))


# -- hartley_transform --------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(5))
def test_hartley_centroid_zero_and_mean_distance_sqrt2(seed):
    x = points(seed, spread=(10.0 ** (seed - 2), 3.0 * 10.0 ** (seed - 2)))
    y = apply(hartley_transform(x), x)
    scale = np.abs(y).max()
    np.testing.assert_allclose(y.mean(axis=0), 0.0, atol=1e-12 * scale)
    assert np.mean(np.linalg.norm(y, axis=1)) == pytest.approx(SQRT2, rel=1e-12)


def test_hartley_is_an_isotropic_similarity():
    T = hartley_transform(points(1))
    s = T[0, 0]
    assert s > 0 and T[1, 1] == s and T[0, 1] == 0 and T[1, 0] == 0
    np.testing.assert_array_equal(T[2], [0.0, 0.0, 1.0])


@pytest.mark.parametrize("a,b", [(3.0, (10.0, -4.0)), (1e-3, (0.0, 0.0)), (250.0, (-1e4, 2e3))])
def test_hartley_normalized_points_do_not_depend_on_the_pixel_frame(a, b):
    # x -> a x + b (a > 0) is undone by the normalization: the same normalized points
    x = points(2)
    y = apply(hartley_transform(x), x)
    z = a * x + np.asarray(b)
    np.testing.assert_allclose(apply(hartley_transform(z), z), y, atol=1e-9)


def test_hartley_of_one_repeated_point_only_translates():
    x = np.tile([[12.0, -7.0]], (6, 1))
    T = hartley_transform(x)
    assert np.all(np.isfinite(T)) and T[0, 0] == 1.0
    np.testing.assert_allclose(apply(T, x), 0.0, atol=1e-12)


# -- common_scale_transforms ----------------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(4))
def test_common_scale_centres_each_image_and_shares_one_scale(seed):
    x1 = points(seed, centre=(100.0, 40.0), spread=(50.0, 20.0))
    x2 = points(seed + 10, centre=(-30.0, 200.0), spread=(200.0, 90.0))  # a different spread
    T1, T2, s = common_scale_transforms(x1, x2)
    for T in (T1, T2):
        assert T[0, 0] == T[1, 1] == s and T[0, 1] == T[1, 0] == 0
        np.testing.assert_array_equal(T[2], [0.0, 0.0, 1.0])
    y1, y2 = apply(T1, x1), apply(T2, x2)
    np.testing.assert_allclose(y1.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(y2.mean(axis=0), 0.0, atol=1e-12)
    # the average of the two images' mean distances is sqrt(2); each image's own is not
    d1, d2 = np.mean(np.linalg.norm(y1, axis=1)), np.mean(np.linalg.norm(y2, axis=1))
    assert 0.5 * (d1 + d2) == pytest.approx(SQRT2, rel=1e-12)
    assert s == pytest.approx(SQRT2 / (0.5 * (mean_distance(x1) + mean_distance(x2))), rel=1e-12)
    assert d1 < SQRT2 < d2
    # unlike Hartley's transform per image, which has two scales
    assert hartley_transform(x1)[0, 0] != pytest.approx(hartley_transform(x2)[0, 0], rel=1e-3)


def test_common_scale_follows_a_common_zoom():
    x1, x2 = points(1), points(2, centre=(0.0, 0.0))
    _, _, s = common_scale_transforms(x1, x2)
    _, _, s5 = common_scale_transforms(5.0 * x1 + 3.0, 5.0 * x2 - 8.0)
    assert s5 == pytest.approx(s / 5.0, rel=1e-12)


def test_common_scale_of_repeated_points_is_one():
    x1, x2 = np.tile([[1.0, 2.0]], (4, 1)), np.tile([[-3.0, 5.0]], (4, 1))  # 1/4: exact means
    T1, T2, s = common_scale_transforms(x1, x2)
    assert s == 1.0
    np.testing.assert_allclose(apply(T1, x1), 0.0, atol=1e-15)
    np.testing.assert_allclose(apply(T2, x2), 0.0, atol=1e-15)


# -- normalize_matrix and normalize_vector --------------------------------------------------------------

@pytest.mark.parametrize("seed", range(5))
def test_normalize_matrix_unit_norm_and_largest_entry_positive(seed):
    M = np.random.default_rng(seed).normal(size=(3, 3))
    N = normalize_matrix(M)
    assert np.linalg.norm(N) == pytest.approx(1.0, rel=1e-15)
    i = np.argmax(np.abs(N))
    assert N.flat[i] > 0 and np.argmax(np.abs(M)) == i
    # a positive multiple of M
    c = N.flat[i] / M.flat[i]
    np.testing.assert_allclose(N, c * M, rtol=1e-14)


@pytest.mark.parametrize("c", [-1.0, 2.5, -1e-300, 1e300, -1e-310])
def test_normalize_matrix_forgets_scale_and_sign(c):
    M = np.random.default_rng(7).normal(size=(3, 3))
    N = normalize_matrix(M)
    # (c * M is subnormal for c = -1e-310: its entries themselves carry errors of about 1e-14)
    np.testing.assert_allclose(normalize_matrix(c * M), N, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(normalize_matrix(N), N, rtol=0, atol=1e-15)  # idempotent


def test_normalize_matrix_leaves_its_input_alone_and_accepts_lists():
    M = np.array([[1.0, -4.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]])
    before = M.copy()
    N = normalize_matrix(M)
    np.testing.assert_array_equal(M, before)
    np.testing.assert_allclose(N, -M / 5.0, rtol=1e-15)  # -4 is the largest: it turns positive
    np.testing.assert_array_equal(normalize_matrix(M.tolist()), N)


@pytest.mark.parametrize("bad", [np.zeros((3, 3)), np.diag([1.0, np.nan, 1.0]), np.diag([np.inf, 1.0, 1.0]),
                                 np.diag([-np.inf, 1.0, 1.0]), np.zeros((0, 3))])
def test_normalize_matrix_rejects_zero_nan_inf_and_empty(bad):
    with pytest.raises(ValueError) as info:
        normalize_matrix(bad)
    assert str(info.value) == "normalize_matrix: expected a finite non-zero matrix"


def test_normalize_matrix_rejects_nan_that_is_not_the_largest_entry():
    M = np.eye(3) * 1e6
    M[0, 1] = np.nan
    with pytest.raises(ValueError, match="^normalize_matrix: expected a finite non-zero matrix$"):
        normalize_matrix(M)


@pytest.mark.parametrize("seed", range(3))
def test_normalize_vector_unit_and_largest_entry_positive(seed):
    v = np.random.default_rng(seed).normal(size=3) * 1e3
    u = normalize_vector(v)
    assert np.linalg.norm(u) == pytest.approx(1.0, rel=1e-15)
    assert u[np.argmax(np.abs(u))] > 0
    np.testing.assert_allclose(np.abs(u), np.abs(v) / np.linalg.norm(v), rtol=1e-15)
    np.testing.assert_allclose(normalize_vector(-v), u, rtol=1e-15)
