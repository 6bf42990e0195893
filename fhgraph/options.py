"""Option dataclasses. Unknown option names are an error, never ignored."""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass

import numpy as np

from ._checks import plain

__all__ = ["SolverOptions", "as_options"]


@dataclass(frozen=True)
class SolverOptions:
    """Levenberg-Marquardt settings (passed to ``gtsam.LevenbergMarquardtParams``).

    Attributes:
        max_iterations: iteration limit of one LM run. ``fhgraph.estimate`` restarts a run that took
            more than 30 iterations from where it ended, with the parameters derived afresh from its F
            and H (up to 10 times, while the cost drops), so in all up to 11 times this;
            ``result.iterations`` counts every iteration.
        relative_tolerance: stop when the cost decreases by less than this fraction.
        absolute_tolerance: stop when the cost decreases by less than this (GTSAM units: half the
            sum of squared whitened residuals, i.e. cost / (2 sigma^2)).
        error_tolerance: stop when the GTSAM cost falls below this.
        lambda_initial, lambda_factor, lambda_lower_bound, lambda_upper_bound: LM damping schedule.
        diagonal_damping: damp with the diagonal of the Hessian (Marquardt) instead of the identity.

    Numbers may be numpy scalars (``np.int64(50)``, ``np.float32(1e-8)``); they are stored as
    Python int and float.
    """

    max_iterations: int = 100
    relative_tolerance: float = 1e-10
    absolute_tolerance: float = 1e-12
    error_tolerance: float = 0.0
    lambda_initial: float = 1e-5
    lambda_factor: float = 10.0
    lambda_lower_bound: float = 0.0
    lambda_upper_bound: float = 1e10
    diagonal_damping: bool = False

    def __post_init__(self):
        # numpy scalars are numbers too; every field is stored as a Python int, float or bool
        m = self.max_iterations
        if isinstance(m, (bool, np.bool_)) or not isinstance(m, numbers.Integral) or not 1 <= m < 2**31:
            raise ValueError(f"max_iterations: expected an integer in 1 .. 2**31 - 1, got {plain(m)!r}")
        object.__setattr__(self, "max_iterations", int(m))
        for name in ("relative_tolerance", "absolute_tolerance", "error_tolerance", "lambda_initial",
                     "lambda_lower_bound", "lambda_upper_bound"):
            val = getattr(self, name)
            if isinstance(val, (bool, np.bool_)) or not isinstance(val, numbers.Real) or not val >= 0 or \
                    (name != "lambda_upper_bound" and not math.isfinite(val)):
                raise ValueError(f"{name}: expected a finite non-negative number, got {plain(val)!r}")
            object.__setattr__(self, name, float(val))
        lf = self.lambda_factor
        if isinstance(lf, (bool, np.bool_)) or not isinstance(lf, numbers.Real) or not (lf > 1 and math.isfinite(lf)):
            raise ValueError(f"lambda_factor: expected a finite number > 1, got {plain(lf)!r}")
        object.__setattr__(self, "lambda_factor", float(lf))
        if not isinstance(self.diagonal_damping, (bool, np.bool_)):
            raise TypeError(f"diagonal_damping: expected True or False, got {plain(self.diagonal_damping)!r}")
        object.__setattr__(self, "diagonal_damping", bool(self.diagonal_damping))


def as_options(options, cls=SolverOptions, name: str = "options"):
    """``options`` as a ``cls``: None (defaults), an instance, or a dict of field names; errors name
    the argument ``name``."""
    if options is None:
        return cls()
    if isinstance(options, cls):
        return options
    if isinstance(options, dict):
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(options) - names)
        if unknown:
            raise ValueError(f"{name}: unknown option name(s) {unknown}; expected some of {sorted(names)}")
        return cls(**options)
    raise TypeError(f"{name}: expected {cls.__name__}, a dict or None, got {type(options).__name__}")
