"""Per-point robust losses for the batched Sampson factors (iteratively reweighted least squares).

GTSAM's ``noiseModel.Robust`` applies its loss to a factor's whole residual vector; our factors hold
all points of a kind, so the loss is applied here, to each point's Sampson distance r_i (pixels: the
norm of its 1 or 2 whitened residual rows), by IRLS: solve with weights w_i = rho'(r_i) / r_i fixed,
recompute the weights at the new estimate, repeat until they settle. A fixed point is a stationary
point of sum_i rho(r_i).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from ._checks import plain

__all__ = ["RobustLoss"]

_KINDS = ("huber", "cauchy", "tukey")


def _positive_float(value, name: str, expected: str) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name}: expected {expected}, got {type(value).__name__}")
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name}: expected {expected}, got {plain(value)!r}")
    return v


@dataclass(frozen=True)
class RobustLoss:
    """A robust loss rho applied to each point's Sampson distance r (pixels).

    kind: "huber" (rho = r^2/2 for r <= c, c r - c^2/2 beyond), "cauchy" (rho = c^2/2 log(1 + r^2/c^2))
    or "tukey" (biweight; rho = c^2/6 (1 - (1 - r^2/c^2)^3) for r <= c, c^2/6 beyond: points beyond c
    get weight 0). scale: c in pixels (e.g. 2-3 sigma), > 0. max_rounds (int >= 1), tolerance (> 0):
    IRLS stopping rule, at most max_rounds solves, fewer when the largest weight change falls below
    tolerance. Numbers may be numpy scalars; they are stored as Python float and int.

    Raises:
        ValueError for a kind not listed or a number out of range (NaN and inf included); TypeError
        for a number of the wrong type (a string, a bool, a float max_rounds).
    """

    kind: str = "cauchy"
    scale: float = 2.0
    max_rounds: int = 20
    tolerance: float = 1e-6

    def __post_init__(self):
        if self.kind not in _KINDS:
            raise ValueError(f"kind: expected one of {', '.join(repr(k) for k in _KINDS)}, got {plain(self.kind)!r}")
        # numpy scalars are numbers too; they are stored as Python float and int
        object.__setattr__(self, "scale", _positive_float(self.scale, "scale", "a positive number of pixels"))
        m = self.max_rounds
        if isinstance(m, (bool, np.bool_)) or not isinstance(m, numbers.Integral):
            raise TypeError(f"max_rounds: expected a positive integer, got {type(m).__name__}")
        if m < 1:
            raise ValueError(f"max_rounds: expected a positive integer, got {plain(m)!r}")
        object.__setattr__(self, "max_rounds", int(m))
        object.__setattr__(self, "tolerance", _positive_float(self.tolerance, "tolerance", "a positive finite number"))

    def rho(self, r: np.ndarray) -> np.ndarray:
        """Loss per point, pixels squared (rho(r) ~ r^2 / 2 near 0)."""
        c, r = self.scale, np.abs(np.asarray(r, dtype=float))
        if self.kind == "huber":
            return np.where(r <= c, 0.5 * r * r, c * r - 0.5 * c * c)
        if self.kind == "cauchy":
            return 0.5 * c * c * np.log1p((r / c) ** 2)
        t = np.minimum(r / c, 1.0)
        return c * c / 6.0 * (1.0 - (1.0 - t * t) ** 3)

    def weight(self, r: np.ndarray) -> np.ndarray:
        """IRLS weight rho'(r) / r per point (1 at r = 0)."""
        c, r = self.scale, np.abs(np.asarray(r, dtype=float))
        if self.kind == "huber":
            return np.where(r <= c, 1.0, c / np.maximum(r, 1e-300))
        if self.kind == "cauchy":
            return 1.0 / (1.0 + (r / c) ** 2)
        return np.where(r < c, (1.0 - (r / c) ** 2) ** 2, 0.0)
