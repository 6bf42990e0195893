"""The Python-driven Levenberg-Marquardt loop (``fhgraph.graph.solve.solve(..., driver="python")``) against
``gtsam.LevenbergMarquardtOptimizer``: the same algorithm, so the same iterates."""

import gtsam
import numpy as np
import pytest

import fhgraph
from fhgraph import viewgraph
from fhgraph.graph import solve as _solve
from fhgraph.options import SolverOptions
from fhgraph.simulate import simulate, simulate_sequence


def _joint_problem(seed, sigma=1.0, perturb=0.0):
    sc = simulate(2, sigma=sigma, rng=seed)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, options={"max_iterations": 1})
    st = r._state
    problem, params = st.problem, st.params
    if perturb:  # start away from the minimum so that LM has work to do (and rejects steps)
        rng = np.random.default_rng(seed)
        params = {k: (v + perturb * rng.normal(size=np.shape(v)) if k != "v" else
                      [x + perturb * rng.normal(size=3) for x in v]) for k, v in params.items()}
        params["e"] = params["e"] / np.linalg.norm(params["e"])
    return problem.graph(), problem.values(params)


@pytest.mark.parametrize("seed, perturb, lam", [(1, 0.0, 1e-5), (2, 0.3, 1e-5), (3, 0.3, 1e3), (4, 1.0, 1e-5)])
def test_python_driver_reproduces_gtsams_iterates_on_a_pair(seed, perturb, lam):
    graph, initial = _joint_problem(seed, perturb=perturb)
    opts = SolverOptions(lambda_initial=lam)
    a = _solve.solve(graph, initial, opts)
    b = _solve.solve(graph, initial, opts, driver="python")
    assert a.iterations == b.iterations and a.status == b.status
    # the same steps; rounding (GTSAM's optimizer and GaussianFactorGraph.optimize eliminate slightly
    # differently) shows on long paths, about 1e-7 midway and 1e-15 at the end
    np.testing.assert_allclose(b.history[:4], a.history[:4], rtol=1e-9)
    np.testing.assert_allclose(b.history, a.history, rtol=1e-6)
    assert graph.error(b.values) == pytest.approx(graph.error(a.values), rel=1e-12)


def test_python_driver_reproduces_gtsams_iterates_on_a_linked_graph(monkeypatch):
    sq = simulate_sequence(4, 2, sigma=1.0, step_degrees=15, rng=5)
    g = fhgraph.ViewGraph()
    for i, j in [(0, 1), (1, 2), (2, 3), (0, 2), (1, 3)]:
        g.add_pair(i, j, sq.x[i], sq.x[j], sq.labels, tracks=np.arange(len(sq.labels)))
    seen = {}

    def capture(graph, initial, options, driver="gtsam"):
        seen.update(graph=graph, initial=initial, options=options, driver=driver)
        return _solve.solve(graph, initial, options, driver=driver)

    monkeypatch.setattr(viewgraph, "solve", capture)
    res = g.optimize()
    assert seen["driver"] == "python" and res.links["homography"] > 0
    a = _solve.solve(seen["graph"], seen["initial"], seen["options"])
    assert a.iterations == res.iterations
    np.testing.assert_allclose(np.array(res.cost_history) / (2 * g.sigma**2), a.history, rtol=1e-9)


def test_python_driver_limits_and_tolerances():
    graph, initial = _joint_problem(6, perturb=0.5)
    out = _solve.solve(graph, initial, SolverOptions(max_iterations=1), driver="python")
    assert out.iterations == 1 and out.status == fhgraph.Status.MAX_ITERATIONS and len(out.history) == 2
    assert out.history[1] < out.history[0]
    big = graph.error(initial) * 2
    out = _solve.solve(graph, initial, SolverOptions(error_tolerance=big), driver="python")
    assert out.iterations == 0 and out.status == fhgraph.Status.CONVERGED
    # diagonal damping is GTSAM's (its Hessian diagonal is not exposed to Python): the same result
    opts = SolverOptions(diagonal_damping=True)
    a, b = _solve.solve(graph, initial, opts), _solve.solve(graph, initial, opts, driver="python")
    np.testing.assert_allclose(b.history, a.history, rtol=1e-12)
    with pytest.raises(ValueError, match="driver"):
        _solve.solve(graph, initial, opts, driver="ceres")


def test_python_driver_passes_the_callers_values_to_python_factors():
    """The point of the Python loop: a factor is called with the Values object being evaluated, where
    GTSAM's optimizer hands it a fresh copy of all variables at every call."""
    key = gtsam.symbol("x", 0)
    seen = []

    def err(this, values, H):
        seen.append(values)
        x = values.atVector(key)
        if H is not None:
            H[0] = np.eye(2)
        return x - np.array([1.0, 2.0])

    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.CustomFactor(gtsam.noiseModel.Unit.Create(2), [key], err))
    values = gtsam.Values()
    values.insert(key, np.zeros(2))
    out = _solve.solve(graph, values, SolverOptions(), driver="python")
    np.testing.assert_allclose(out.values.atVector(key), [1.0, 2.0], atol=1e-12)
    assert out.status == fhgraph.Status.CONVERGED
    assert seen[0] is values and seen[1] is values  # the first error and the first linearization
    seen.clear()
    _solve.solve(graph, values, SolverOptions())
    assert not any(v is values for v in seen[1:])  # GTSAM's optimizer: copies


# -- issue 14, item 5: a solver that never moved is not "converged" -----------------------------------
@pytest.mark.parametrize("driver", ["gtsam", "python"])
def test_damping_beyond_its_upper_bound_is_no_progress(driver):
    graph, initial = _joint_problem(6, perturb=0.3)
    out = _solve.solve(graph, initial, SolverOptions(lambda_initial=1e300), driver=driver)
    assert out.status is fhgraph.Status.NO_PROGRESS and out.iterations == 0
    assert graph.error(out.values) == graph.error(initial)
    ok = _solve.solve(graph, initial, SolverOptions(), driver=driver)  # the default damping gets somewhere
    assert ok.status is fhgraph.Status.CONVERGED and graph.error(ok.values) < 0.9 * graph.error(initial)


def test_estimate_that_takes_no_step_reports_no_progress():
    sc = simulate(2, rng=0)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, options={"lambda_initial": 1e300})
    default = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    assert r.status is fhgraph.Status.NO_PROGRESS and r.iterations == 0
    assert r.final_cost == pytest.approx(r.initial_cost, rel=1e-12)
    assert default.status is fhgraph.Status.CONVERGED and default.final_cost < 0.7 * r.final_cost


def test_starting_at_a_noise_free_optimum_is_converged_not_no_progress():
    """At an exact optimum no step lowers the cost and LM raises lambda to its bound: that is convergence."""
    sc = simulate(2, sigma=0.0, rng=1)
    for driver in ("gtsam", "python"):
        r = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
        st = r._state
        out = _solve.solve(st.problem.graph(), st.problem.values(st.params), SolverOptions(), driver=driver)
        assert out.status is fhgraph.Status.CONVERGED


def test_initial_F_of_rank_3_or_1_is_a_value_error():
    sc = simulate(2, rng=0)
    for F in (np.eye(3), np.diag([1.0, 0.0, 0.0])):
        with pytest.raises(ValueError, match=r"^initial\['F'\]: expected a rank-2 fundamental matrix"):
            fhgraph.estimate(sc.x1, sc.x2, sc.labels, initial={"F": F})
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, initial={"F": sc.F})  # rank 2: accepted
    assert r.status is fhgraph.Status.CONVERGED
