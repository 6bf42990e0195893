"""Jacobian checker for GTSAM factors: central differences through ``retract``.

Like GTSAM's ``numerical_derivative.py`` and Theseus' ``check_jacobians``: every variable of the
factor is perturbed along each direction of its tangent space (``Unit3.retract`` for the epipole,
``Rot3.retract`` for rotations, plain addition for vectors) and the whitened error is differenced centrally.
"""

from __future__ import annotations

import gtsam
import numpy as np

__all__ = ["numerical_jacobians", "analytic_jacobians", "max_jacobian_error", "matrix_central_difference"]


def _manifold(values: gtsam.Values, key: int):
    """The Unit3 or Rot3 at key, or None for a vector."""
    for get in (values.atUnit3, values.atRot3):
        try:
            return get(key)
        except RuntimeError:
            pass
    return None


def _perturbed(values: gtsam.Values, key: int, delta: np.ndarray) -> gtsam.Values:
    out = gtsam.Values(values)
    m = _manifold(values, key)
    out.update(key, values.atVector(key) + delta if m is None else m.retract(delta))
    return out


def _dim(values: gtsam.Values, key: int) -> int:
    m = _manifold(values, key)
    if m is None:
        return len(values.atVector(key))
    return 2 if isinstance(m, gtsam.Unit3) else 3


def numerical_jacobians(factor, values: gtsam.Values, eps: float = 1e-6) -> np.ndarray:
    """(m, sum of tangent dims) central-difference Jacobian of ``factor.whitenedError``."""
    cols = []
    for key in factor.keys():
        for d in range(_dim(values, key)):
            delta = np.zeros(_dim(values, key))
            delta[d] = eps
            plus = factor.whitenedError(_perturbed(values, key, delta))
            minus = factor.whitenedError(_perturbed(values, key, -delta))
            cols.append((plus - minus) / (2 * eps))
    return np.column_stack(cols)


def analytic_jacobians(factor, values: gtsam.Values) -> np.ndarray:
    """(m, sum of tangent dims) whitened Jacobian of the factor's own linearization."""
    A, _ = factor.linearize(values).jacobian()
    return A


def max_jacobian_error(factor, values: gtsam.Values, eps: float = 1e-6) -> float:
    """max |analytic - numerical| / (1 + max |analytic|) over all entries."""
    Ja, Jn = analytic_jacobians(factor, values), numerical_jacobians(factor, values, eps)
    return float(np.max(np.abs(Ja - Jn)) / (1.0 + np.max(np.abs(Ja))))


def matrix_central_difference(fun, M: np.ndarray, eps: float = 1e-7) -> np.ndarray:
    """d fun / d vec(M) by central differences, vec row-major: (*fun(M).shape, 9) for a (3, 3) M."""
    cols = []
    for i in range(9):
        d = np.zeros(9)
        d[i] = eps
        cols.append((fun((M.ravel() + d).reshape(3, 3)) - fun((M.ravel() - d).reshape(3, 3))) / (2 * eps))
    return np.stack(cols, axis=-1)
