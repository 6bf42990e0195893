"""Levenberg-Marquardt on a graph (GTSAM's optimizer, or its steps driven from Python) and what happened."""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from ..options import SolverOptions
from ..results import Status

__all__ = ["SolveOutput", "solve", "lm_params"]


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


def _stuck(options: SolverOptions, history: list, iterations: int) -> bool:
    """After LM gave up at the largest damping: True unless it had converged anyway (the cost at most
    the absolute or error tolerance, so that no decrease beyond it is possible, or the last accepted
    step already passed the convergence test)."""
    if history[-1] <= max(options.absolute_tolerance, options.error_tolerance):
        return False
    if iterations == 0 or len(history) < 2:
        return True
    return not gtsam.checkConvergence(options.relative_tolerance, options.absolute_tolerance,
                                      options.error_tolerance, history[-2], history[-1])


def solve(graph: gtsam.NonlinearFactorGraph, initial: gtsam.Values, options: SolverOptions,
          driver: str = "gtsam") -> SolveOutput:
    """Optimize ``graph`` from ``initial`` by Levenberg-Marquardt.

    ``driver="gtsam"``: ``gtsam.LevenbergMarquardtOptimizer``. ``driver="python"``: the same
    algorithm with its outer loop in Python (:func:`_solve_python`), for graphs with many variables
    (falls back to GTSAM's optimizer for ``diagonal_damping``).
    """
    if driver == "python" and not options.diagonal_damping:
        return _solve_python(graph, initial, options)
    if driver not in ("gtsam", "python"):
        raise ValueError(f"driver: expected 'gtsam' or 'python', got {driver!r}")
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
    # GTSAM's LM stops without notice when lambda reaches its upper bound ("cannot decrease error with
    # maximum lambda"); a search that converged leaves lambda below it
    if opt.lambda_() >= options.lambda_upper_bound and _stuck(options, history, its):
        status = Status.NO_PROGRESS
    return SolveOutput(values=values, iterations=int(its), status=status, history=history)


def _solve_python(graph: gtsam.NonlinearFactorGraph, initial: gtsam.Values, options: SolverOptions) -> SolveOutput:
    """``gtsam.LevenbergMarquardtOptimizer``'s algorithm (identity damping, fixed lambda factor) with
    the loop in Python; GTSAM linearizes, eliminates and retracts.

    Why: inside GTSAM's optimizer the values live in C++, and every call of a Python
    ``CustomFactor`` gets a fresh Python copy of all of them, so one pass over the graph costs
    factors x variables; a graph linearized from Python passes the caller's own ``Values`` object
    (measured in ``benchmarks/bench_viewgraph.py``, part 2b). The steps are GTSAM's (``tryLambda``):
    solve the system damped by lambda I; a step whose linearized cost change is positive is tried,
    kept when the cost drops by more than 1e-3 of the predicted drop (then lambda / factor) and
    otherwise lambda * factor, up to ``lambda_upper_bound`` (then it gives up: Status.NO_PROGRESS); the
    search stops when the cost change is below ``relative_tolerance`` of the cost; convergence by
    ``gtsam.checkConvergence``.
    """
    o = options
    values = initial
    error = graph.error(values)
    history = [error]
    lam, iterations = o.lambda_initial, 0
    zero = values.zeroVectors()
    dims = {k: len(zero.at(k)) for k in values.keys()}
    if error <= o.error_tolerance:
        return SolveOutput(values=values, iterations=0, status=Status.CONVERGED, history=history)
    converged = gave_up = lam >= o.lambda_upper_bound  # GTSAM tries no step then
    while iterations < o.max_iterations and not converged:
        linear = graph.linearize(values)
        old_linear = linear.error(zero)
        new_values, new_error = values, error
        while True:
            damped = linear.clone()
            s = np.sqrt(lam)
            for k, d in dims.items():
                damped.add(gtsam.JacobianFactor(k, s * np.eye(d), np.zeros(d), gtsam.noiseModel.Unit.Create(d)))
            try:
                delta = damped.optimize()
            except RuntimeError:  # an indeterminant system: damp more
                delta = None
            success = stop = False
            if delta is not None:
                linear_change = old_linear - linear.error(delta)
                if linear_change >= 0:
                    trial = values.retract(delta)
                    trial_error = graph.error(trial)
                    change = error - trial_error
                    if linear_change > np.finfo(float).eps * old_linear:
                        success = change / linear_change > 1e-3  # GTSAM's minModelFidelity
                    stop = abs(change) < o.relative_tolerance * error
            if success:
                new_values, new_error = trial, trial_error
                lam = max(lam / o.lambda_factor, o.lambda_lower_bound)
                break
            if stop:
                break
            lam *= o.lambda_factor
            if lam >= o.lambda_upper_bound:
                gave_up = True
                break
        if gave_up:  # as GTSAM: no step lowered the cost even at the largest damping
            break
        iterations += 1
        converged = gtsam.checkConvergence(o.relative_tolerance, o.absolute_tolerance, o.error_tolerance,
                                           error, new_error)
        values, error = new_values, new_error
        history.append(error)
    if gave_up and _stuck(o, history, iterations):
        status = Status.NO_PROGRESS
    else:
        status = Status.CONVERGED if converged or gave_up else Status.MAX_ITERATIONS
    return SolveOutput(values=values, iterations=iterations, status=status, history=history)

