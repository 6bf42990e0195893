"""distinct_matches: the first copy of every distinct match, against numpy's row-wise unique."""

import numpy as np
import pytest

from fhgraph.detection.subsample import distinct_matches


def _reference(x1, x2):
    _, first = np.unique(np.column_stack([x1, x2]), axis=0, return_index=True)
    return np.sort(first)


@pytest.mark.parametrize("seed", range(40))
def test_distinct_matches_are_the_first_copies_of_numpys_unique_rows(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 300))
    if seed % 2:  # few values: many repeats, and many matches sharing one point but not the other
        x1, x2 = rng.integers(0, 5, (n, 2)).astype(float), rng.integers(0, 3, (n, 2)).astype(float)
    else:  # real-valued matches with a few copies appended anywhere
        x1, x2 = rng.uniform(0, 500, (n, 2)), rng.uniform(0, 500, (n, 2))
        i = rng.integers(0, n, 5)
        x1, x2 = np.vstack([x1, x1[i]]), np.vstack([x2, x2[i]])
        p = rng.permutation(len(x1))
        x1, x2 = x1[p], x2[p]
    np.testing.assert_array_equal(distinct_matches(x1, x2), _reference(x1, x2))


def test_distinct_matches_with_the_same_key_are_both_kept():
    # the key is x1 + 1.618.. y1 + 2.718.. x2 + 3.14159.. y2: these two differ but share it
    x1 = np.array([[0.0, 1.0], [1.6180339887498949, 0.0], [0.0, 1.0]])
    x2 = np.zeros((3, 2))
    np.testing.assert_array_equal(distinct_matches(x1, x2), [0, 1])
    np.testing.assert_array_equal(distinct_matches(x1[:2], x2[:2]), [0, 1])
