"""Running Levenberg-Marquardt on a graph and recording what happened."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import gtsam

from .options import SolverOptions

__all__ = ["Status", "SolveOutput", "solve"]


class Status(str, enum.Enum):
    """How an estimate ended."""

    CONVERGED = "converged"
    MAX_ITERATIONS = "max_iterations"
    LINEAR = "linear"  # closed form, no iterations (method="linear")

    def __str__(self) -> str:
        return self.value


@dataclass
class SolveOutput:
    values: gtsam.Values
    iterations: int
    status: Status
    history: list  # GTSAM errors (half the whitened chi^2), initial value first


def lm_params(options: SolverOptions) -> gtsam.LevenbergMarquardtParams:
    p = gtsam.LevenbergMarquardtParams()
    p.setMaxIterations(options.max_iterations)
    p.setRelativeErrorTol(options.relative_tolerance)
    p.setAbsoluteErrorTol(options.absolute_tolerance)
    p.setErrorTol(options.error_tolerance)
    p.setlambdaInitial(options.lambda_initial)
    p.setlambdaFactor(options.lambda_factor)
    p.setlambdaLowerBound(options.lambda_lower_bound)
    p.setlambdaUpperBound(options.lambda_upper_bound)
    p.setDiagonalDamping(options.diagonal_damping)
    return p


def solve(graph: gtsam.NonlinearFactorGraph, initial: gtsam.Values, options: SolverOptions) -> SolveOutput:
    """Optimize ``graph`` from ``initial`` with ``gtsam.LevenbergMarquardtOptimizer``."""
    params = lm_params(options)
    history = []

    def hook(it, before, after):  # GTSAM reports the error before the first iteration too
        if not history:
            history.append(before)
        history.append(after)

    params.iterationHook = hook
    opt = gtsam.LevenbergMarquardtOptimizer(graph, initial, params)
    values = opt.optimize()
    if not history:
        history.append(graph.error(initial))
    its = opt.iterations()
    converged = True
    if its >= options.max_iterations and len(history) >= 2:
        converged = gtsam.checkConvergence(options.relative_tolerance, options.absolute_tolerance,
                                           options.error_tolerance, history[-2], history[-1])
    status = Status.CONVERGED if converged else Status.MAX_ITERATIONS
    return SolveOutput(values=values, iterations=int(its), status=status, history=history)
