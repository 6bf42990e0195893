"""The exact k nearest neighbours of the energy labelling (OpenCV's kd-tree, float64 ranking)."""

import numpy as np
import pytest

from fhgraph.detection.neighbours import nearest_neighbours


def _brute(Z, k):
    """Every pairwise float64 distance, the row itself excluded, sorted by (distance, index)."""
    d = np.sqrt(((Z[:, None, :] - Z[None, :, :]) ** 2).sum(axis=2))
    np.fill_diagonal(d, np.inf)
    idx = np.argsort(d, axis=1, kind="stable")[:, :k]  # stable: ties by index
    return np.take_along_axis(d, idx, axis=1), idx


@pytest.mark.parametrize("seed", range(12))
def test_neighbours_equal_brute_force_with_ties_and_copies(seed):
    """Random points in the units of pixel matches (x1, x2), with exact copies of some rows (SIFT
    keypoints repeated at one position) and points on an integer grid (many equal distances): the
    same distances and, ties broken by index, the same neighbours as brute force."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(20, 400))
    Z = rng.uniform(0, 1000, (n, 4))
    if seed % 3 == 1:  # copies
        Z[rng.integers(0, n, n // 5)] = Z[rng.integers(0, n, n // 5)]
    if seed % 3 == 2:  # a grid: ties everywhere
        Z = rng.integers(0, 6, (n, 4)).astype(float)
    k = int(rng.integers(1, 15))
    d, nb = nearest_neighbours(Z, k)
    d0, nb0 = _brute(Z, k)
    np.testing.assert_array_equal(d, d0)
    if seed % 3 != 2:  # with more tied rows than the candidates asked, which tied rows come back is FLANN's
        np.testing.assert_array_equal(nb, nb0)
    assert not np.any(nb == np.arange(n)[:, None])  # never the row itself, even beside its copies


def test_neighbours_of_tiny_sets_and_k_beyond_n():
    Z = np.array([[0.0, 0, 0, 0], [1, 0, 0, 0], [3, 0, 0, 0]])
    d, nb = nearest_neighbours(Z, 10)  # capped at n - 1
    np.testing.assert_array_equal(nb, [[1, 2], [0, 2], [1, 0]])
    np.testing.assert_allclose(d, [[1, 3], [1, 2], [2, 3]])
    for n in (0, 1):
        d, nb = nearest_neighbours(np.zeros((n, 4)), 5)
        assert d.shape == nb.shape == (n, 0)


def test_neighbours_far_from_the_origin_are_exact():
    """float32 candidates about the box's centre: 1e7 units from the origin (float32 spacing 1 there),
    points 0.01-1000 units apart still get their exact neighbours."""
    rng = np.random.default_rng(3)
    Z = np.vstack([rng.uniform(0, 1000, (300, 4)), rng.uniform(0, 0.5, (50, 4))]) + 1e7
    d, nb = nearest_neighbours(Z, 8)
    d0, nb0 = _brute(Z, 8)
    np.testing.assert_array_equal(d, d0)
    np.testing.assert_array_equal(nb, nb0)
