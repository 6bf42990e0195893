"""Tests of fhgraph/datasets/planes3d.py: least-squares planes and sequential-RANSAC plane labels."""

from __future__ import annotations

import numpy as np
import pytest

from fhgraph import DegenerateError
from fhgraph.datasets import CORRIDOR_PLANE_THRESHOLD, corridor, plane_labels_from_points3d
from fhgraph.datasets.planes3d import plane_fit

THRESHOLD = 0.1


def points_on_plane(gen, n, normal, offset, half_extent, centre, noise):
    """n points on n . X + offset = 0 in a square patch around centre, with uniform normal noise."""
    normal = np.asarray(normal, dtype=float)
    offset = offset / np.linalg.norm(normal)
    normal = normal / np.linalg.norm(normal)
    basis = np.linalg.svd(normal[None, :])[2][1:]  # two unit vectors orthogonal to the normal
    centre = np.asarray(centre, dtype=float)
    centre = centre - (normal @ centre + offset) * normal  # on the plane
    uv = gen.uniform(-half_extent, half_extent, size=(n, 2))
    return centre + uv @ basis + gen.uniform(-noise, noise, size=(n, 1)) * normal


PLANES = [  # (normal, offset, points, centre of the patch): sizes all different
    ([0.0, 0.0, 1.0], 0.0, 120, [5.0, 5.0, 0.0]),  # z = 0
    ([1.0, 0.0, 0.0], 0.0, 80, [0.0, 5.0, 5.0]),  # x = 0
    ([0.0, 1.0, 1.0], -14.0, 50, [5.0, 7.0, 7.0]),  # y + z = 14, slanted
]


def distance_to(X, normal, offset):
    normal = np.asarray(normal, dtype=float)
    return np.abs(X @ normal + offset) / np.linalg.norm(normal)


@pytest.fixture(scope="module")
def scene():
    """Points on 3 planes (noise below threshold / 3), then clutter at least 3 thresholds from all."""
    gen = np.random.default_rng(123)
    parts, truth = [], []
    for k, (normal, offset, n, centre) in enumerate(PLANES):
        parts.append(points_on_plane(gen, n, normal, offset, 3.5, centre, THRESHOLD / 3))
        truth.append(np.full(n, k))
    clutter = gen.uniform(-1.0, 11.0, size=(400, 3))
    far = np.all([distance_to(clutter, nrm, off) > 3 * THRESHOLD for nrm, off, _, _ in PLANES], axis=0)
    clutter = clutter[far][:60]
    assert len(clutter) == 60
    X = np.vstack(parts + [clutter])
    labels = np.concatenate(truth + [np.full(len(clutter), -1)])
    order = gen.permutation(len(X))  # so that the labels are not sorted by position
    return X[order], labels[order]


def test_plane_fit_recovers_an_exact_plane():
    gen = np.random.default_rng(0)
    X = points_on_plane(gen, 30, [1.0, -2.0, 0.5], 3.0, 2.0, [1.0, 1.0, 1.0], 0.0)
    pi = plane_fit(X)
    expected = np.array([1.0, -2.0, 0.5, 3.0]) / np.linalg.norm([1.0, -2.0, 0.5])
    expected = -expected  # sign convention: largest |normal| entry positive (here -2 -> +2)
    np.testing.assert_allclose(pi, expected, atol=1e-12)
    assert np.linalg.norm(pi[:3]) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(np.column_stack([X, np.ones(len(X))]) @ pi, 0.0, atol=1e-12)
    np.testing.assert_allclose(plane_fit(X[::-1]), pi, atol=1e-12)  # order of the points is irrelevant


def test_plane_fit_minimizes_the_sum_of_squared_distances():
    gen = np.random.default_rng(1)
    X = points_on_plane(gen, 200, [0.3, 0.2, 1.0], -1.0, 5.0, [0.0, 0.0, 1.0], 0.3)
    pi = plane_fit(X)

    def cost(p):
        p = p / np.linalg.norm(p[:3])
        return np.sum((X @ p[:3] + p[3]) ** 2)

    best = cost(pi)
    for _ in range(50):
        assert cost(pi + 1e-3 * gen.standard_normal(4)) > best


def test_plane_fit_rejects_degenerate_and_misshaped_input():
    line = np.outer(np.arange(5.0), [1.0, 2.0, 3.0])
    with pytest.raises(DegenerateError, match="X: the points are \\(nearly\\) collinear"):
        plane_fit(line)
    with pytest.raises(ValueError, match="X: a plane needs at least 3 points, got 2"):
        plane_fit(np.eye(3)[:2])
    with pytest.raises(ValueError, match=r"X: expected shape \(N, 3\), got \(4, 2\)"):
        plane_fit(np.ones((4, 2)))
    with pytest.raises(ValueError, match="X: contains non-finite"):
        plane_fit(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, np.nan, 0.0]]))


def test_recovers_the_three_planes_exactly(scene):
    X, truth = scene
    labels = plane_labels_from_points3d(X, threshold=THRESHOLD, rng=0)
    assert labels.shape == (len(X),)
    assert labels.dtype.kind == "i"
    # the sizes 120 > 80 > 50 fix the label order, so no permutation is needed
    np.testing.assert_array_equal(labels, truth)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_other_seeds_give_the_same_planes(scene, seed):
    X, truth = scene
    np.testing.assert_array_equal(plane_labels_from_points3d(X, threshold=THRESHOLD, rng=seed), truth)


def test_seed_is_deterministic(scene):
    X, _ = scene
    # few iterations and a loose threshold, so that the result really depends on the draws
    kwargs = dict(threshold=1.0, iterations=5, min_points=5)
    a = plane_labels_from_points3d(X, rng=42, **kwargs)
    b = plane_labels_from_points3d(X, rng=42, **kwargs)
    c = plane_labels_from_points3d(X, rng=np.random.default_rng(42), **kwargs)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    runs = [plane_labels_from_points3d(X, rng=s, **kwargs) for s in range(5)]
    assert any(not np.array_equal(runs[0], r) for r in runs[1:])


def test_labels_are_numbered_by_decreasing_size(scene):
    X, _ = scene
    labels = plane_labels_from_points3d(X, threshold=1.0, rng=3, min_points=5)
    sizes = np.bincount(labels[labels >= 0])
    assert len(sizes) >= 3
    assert np.all(np.diff(sizes) <= 0)


def test_max_planes_and_min_points_stop_the_search(scene):
    X, truth = scene
    one = plane_labels_from_points3d(X, threshold=THRESHOLD, rng=0, max_planes=1)
    np.testing.assert_array_equal(one, np.where(truth == 0, 0, -1))
    # the 50-point plane is below min_points: only the two larger planes are kept
    two = plane_labels_from_points3d(X, threshold=THRESHOLD, rng=0, min_points=60)
    np.testing.assert_array_equal(two, np.where(truth == 2, -1, truth))


def test_pure_clutter_gives_no_plane():
    X = np.random.default_rng(5).uniform(0.0, 10.0, size=(200, 3))
    labels = plane_labels_from_points3d(X, threshold=0.01, rng=0)
    np.testing.assert_array_equal(labels, -1)


def test_input_checks_name_the_argument(scene):
    X, _ = scene
    with pytest.raises(TypeError, match="threshold"):
        plane_labels_from_points3d(X)  # threshold is a required keyword
    with pytest.raises(TypeError):
        plane_labels_from_points3d(X, 0.1)  # and keyword-only
    with pytest.raises(ValueError, match="threshold: expected a finite number > 0, got -0.1"):
        plane_labels_from_points3d(X, threshold=-0.1)
    with pytest.raises(ValueError, match="min_points: expected an int >= 3, got 2"):
        plane_labels_from_points3d(X, threshold=0.1, min_points=2)
    with pytest.raises(ValueError, match="max_planes: expected an int >= 1, got 0"):
        plane_labels_from_points3d(X, threshold=0.1, max_planes=0)
    with pytest.raises(ValueError, match="iterations: expected an int >= 1, got 0"):
        plane_labels_from_points3d(X, threshold=0.1, iterations=0)
    with pytest.raises(TypeError, match="rng: expected a numpy.random.Generator, an int seed or None, got str"):
        plane_labels_from_points3d(X, threshold=0.1, rng="0")
    with pytest.raises(ValueError, match=r"X: expected shape \(N, 3\)"):
        plane_labels_from_points3d(X[:, :2], threshold=0.1)


def test_corridor_default_threshold_finds_the_walls_and_the_floor():
    X = corridor().points3d
    labels = plane_labels_from_points3d(X, threshold=CORRIDOR_PLANE_THRESHOLD, rng=0)
    sizes = np.bincount(labels[labels >= 0])
    assert np.all(sizes[:3] >= 80)
    normals = [plane_fit(X[labels == k]) for k in range(3)]
    # world Y is (nearly) vertical, X across the corridor: one floor (normal ~ Y), two walls (~ X)
    along_y = [k for k, pi in enumerate(normals) if abs(pi[1]) > 0.95]
    along_x = [k for k, pi in enumerate(normals) if abs(pi[0]) > 0.95]
    assert len(along_y) == 1 and len(along_x) == 2
    # the walls are parallel and about 7 units apart
    w1, w2 = (normals[k] for k in along_x)
    assert abs(w1[:3] @ w2[:3]) > 0.98
    assert abs(w1[3] - w2[3] * np.sign(w1[:3] @ w2[:3])) == pytest.approx(7.0, abs=0.5)
