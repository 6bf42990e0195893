import numpy as np
import pytest

from fhgraph.metrics import compatibility, epipolar_error, transfer_error


def test_transfer_error_of_a_known_shift():
    x1 = np.array([[0.0, 0.0], [10.0, 5.0], [3.0, -2.0]])
    H = np.array([[1.0, 0, 3.0], [0, 1.0, 4.0], [0, 0, 1.0]])  # shift by (3, 4): error 5 to x1
    assert transfer_error(H, x1, x1) == pytest.approx(5.0)
    assert transfer_error(2.0 * H, x1, x1 + [3.0, 4.0]) == pytest.approx(0.0, abs=1e-12)


def test_epipolar_error_of_known_lines():
    # F for pure x-translation: epipolar lines are rows y = const, so the error is the y offset
    F = np.array([[0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    x1 = np.array([[1.0, 2.0], [5.0, -1.0]])
    x2 = x1 + [[7.0, 0.5], [-2.0, 0.5]]
    assert epipolar_error(F, x1, x2) == pytest.approx(0.5)


def test_compatibility_zero_for_compatible_and_positive_otherwise(rng):
    e, A, v = rng.normal(size=3), rng.normal(size=(3, 3)), rng.normal(size=3)
    S = np.array([[0, -e[2], e[1]], [e[2], 0, -e[0]], [-e[1], e[0], 0]])
    F, H = S @ A, A - np.outer(e, v)
    assert compatibility(H, F) < 1e-13
    assert compatibility(-5 * H, 2 * F) < 1e-13
    assert compatibility(H + 0.1 * rng.normal(size=(3, 3)), F) > 1e-3
