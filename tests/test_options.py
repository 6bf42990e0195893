"""fhgraph.SolverOptions and fhgraph.options.as_options: validation, unknown names, immutability."""

import dataclasses
import math

import numpy as np
import pytest

import fhgraph
from fhgraph import SolverOptions
from fhgraph.options import as_options
from fhgraph.simulate import simulate

FIELDS = {f.name for f in dataclasses.fields(SolverOptions)}
FLOATS = ["relative_tolerance", "absolute_tolerance", "error_tolerance", "lambda_initial", "lambda_lower_bound",
          "lambda_upper_bound"]


@pytest.fixture(scope="module")
def sc():
    return simulate(2, sigma=0.5, rng=0)


def test_frozen():
    o = SolverOptions()
    for name in FIELDS:
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(o, name, getattr(o, name))
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.new_name = 1
    assert dataclasses.replace(o, max_iterations=7).max_iterations == 7 and o.max_iterations != 7


def test_equal_options_are_equal_and_hashable():
    a, b = SolverOptions(max_iterations=5), SolverOptions(max_iterations=5)
    assert a == b and hash(a) == hash(b) and len({a, b, SolverOptions()}) == 2


@pytest.mark.parametrize("bad", [0, -1, 2**31, 1.0, 10.5, True, "100", None])
def test_max_iterations_must_be_a_positive_int32(bad):
    with pytest.raises(ValueError) as info:
        SolverOptions(max_iterations=bad)
    assert str(info.value) == f"max_iterations: expected an integer in 1 .. 2**31 - 1, got {bad!r}"


def test_numpy_integer_max_iterations_becomes_an_int():
    o = SolverOptions(max_iterations=np.int64(2**31 - 1))
    assert type(o.max_iterations) is int and o.max_iterations == 2**31 - 1
    assert SolverOptions(max_iterations=1).max_iterations == 1


@pytest.mark.parametrize("name", FLOATS)
@pytest.mark.parametrize("bad", [-1e-300, -1.0, math.nan, True, "0", None, 1j])
def test_tolerances_and_lambdas_must_be_non_negative_numbers(name, bad):
    with pytest.raises(ValueError) as info:
        SolverOptions(**{name: bad})
    assert str(info.value) == f"{name}: expected a finite non-negative number, got {bad!r}"


@pytest.mark.parametrize("name", FLOATS)
def test_only_the_lambda_upper_bound_may_be_infinite(name):
    if name == "lambda_upper_bound":
        assert SolverOptions(**{name: math.inf}).lambda_upper_bound == math.inf
    else:
        with pytest.raises(ValueError, match=f"^{name}: expected a finite non-negative number, got inf$"):
            SolverOptions(**{name: math.inf})
    assert getattr(SolverOptions(**{name: 0}), name) == 0  # zero is allowed everywhere


@pytest.mark.parametrize("bad", [1.0, 0.5, 0, -2.0, math.inf, math.nan, True, "10"])
def test_lambda_factor_must_exceed_one(bad):
    with pytest.raises(ValueError) as info:
        SolverOptions(lambda_factor=bad)
    assert str(info.value) == f"lambda_factor: expected a finite number > 1, got {bad!r}"
    assert SolverOptions(lambda_factor=1.0 + 1e-12).lambda_factor > 1


@pytest.mark.parametrize("bad", [1, 0, "yes", None])
def test_diagonal_damping_must_be_a_bool(bad):
    with pytest.raises(TypeError) as info:
        SolverOptions(diagonal_damping=bad)
    assert str(info.value) == f"diagonal_damping: expected True or False, got {bad!r}"


# -- as_options ---------------------------------------------------------------------------------------

def test_as_options_none_instance_and_dict():
    assert as_options(None) == SolverOptions()
    o = SolverOptions(max_iterations=3)
    assert as_options(o) is o
    d = {"max_iterations": 3, "lambda_factor": 4.0, "diagonal_damping": True}
    assert as_options(d) == SolverOptions(max_iterations=3, lambda_factor=4.0, diagonal_damping=True)
    assert as_options({}) == SolverOptions()


def test_as_options_validates_dict_values():
    with pytest.raises(ValueError, match=r"^max_iterations: expected an integer"):
        as_options({"max_iterations": 0})


def test_unknown_option_names_are_an_error_naming_them_all():
    with pytest.raises(ValueError) as info:
        as_options({"max_iter": 5, "tolerance": 1e-3, "max_iterations": 5})
    msg = str(info.value)
    assert msg.startswith("options: unknown option name(s) ['max_iter', 'tolerance']; expected some of [")
    for name in FIELDS:
        assert repr(name) in msg.split("expected some of")[1]


@pytest.mark.parametrize("bad", [[("max_iterations", 3)], "max_iterations=3", 3, fhgraph.PlaneDetectionOptions()])
def test_other_types_are_a_type_error(bad):
    with pytest.raises(TypeError) as info:
        as_options(bad)
    assert str(info.value) == f"options: expected SolverOptions, a dict or None, got {type(bad).__name__}"


# -- through estimate ---------------------------------------------------------------------------------

def test_estimate_rejects_unknown_names_and_bad_types(sc):
    with pytest.raises(ValueError, match=r"^options: unknown option name\(s\) \['maxIterations'\]"):
        fhgraph.estimate(sc.x1, sc.x2, sc.labels, options={"maxIterations": 5})
    with pytest.raises(TypeError, match="^options: expected SolverOptions, a dict or None, got int$"):
        fhgraph.estimate(sc.x1, sc.x2, sc.labels, options=5)


def test_a_dict_and_the_equal_instance_give_the_same_estimate(sc):
    d = {"max_iterations": 2, "lambda_initial": 1e-3}
    a = fhgraph.estimate(sc.x1, sc.x2, sc.labels, options=d)
    b = fhgraph.estimate(sc.x1, sc.x2, sc.labels, options=SolverOptions(**d))
    np.testing.assert_array_equal(a.F, b.F)
    assert a.iterations == b.iterations and a.cost_history == b.cost_history


def test_max_iterations_limits_the_solver(sc):
    free = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    assert free.status is fhgraph.Status.CONVERGED and free.iterations >= 3
    for k in range(1, free.iterations):
        r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, options={"max_iterations": k})
        assert r.status is fhgraph.Status.MAX_ITERATIONS
        assert r.iterations == k and len(r.cost_history) == k + 1
        assert r.final_cost >= free.final_cost * (1 - 1e-12)


def test_an_error_tolerance_above_the_initial_cost_stops_before_the_first_iteration(sc):
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, options={"error_tolerance": 1e12})
    assert r.iterations == 0 and len(r.cost_history) == 1
    assert r.final_cost == pytest.approx(r.initial_cost, rel=1e-12)
    assert r.final_cost > fhgraph.estimate(sc.x1, sc.x2, sc.labels).final_cost


def test_numpy_scalars_are_accepted_and_stored_as_python_numbers():
    o = SolverOptions(max_iterations=np.int64(50), relative_tolerance=np.float32(1e-8), lambda_factor=np.float64(5),
                      lambda_upper_bound=np.float32(np.inf), diagonal_damping=np.bool_(True))
    assert o == SolverOptions(max_iterations=50, relative_tolerance=float(np.float32(1e-8)), lambda_factor=5.0,
                              lambda_upper_bound=float("inf"), diagonal_damping=True)
    assert type(o.max_iterations) is int and type(o.relative_tolerance) is float and type(o.diagonal_damping) is bool
    assert "np." not in repr(o)
    sc = simulate(1, sigma=1.0, rng=3)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, options={"max_iterations": np.int64(50),
                                                           "relative_tolerance": np.float32(1e-8)})
    assert r.status == "converged"


@pytest.mark.parametrize("kwargs,message", [
    ({"max_iterations": np.int64(0)}, r"max_iterations: expected an integer in 1 \.\. 2\*\*31 - 1, got 0$"),
    ({"relative_tolerance": np.float32(-1.0)}, "relative_tolerance: expected a finite non-negative number, got -1.0$"),
    ({"lambda_factor": np.float32(0.5)}, "lambda_factor: expected a finite number > 1, got 0.5$"),
    ({"error_tolerance": np.float64("nan")}, "error_tolerance: expected a finite non-negative number, got nan$"),
])
def test_messages_show_plain_values(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SolverOptions(**kwargs)


def test_unknown_option_names_and_bad_types():
    with pytest.raises(ValueError, match=r"options: unknown option name\(s\) \['max_iter'\]"):
        as_options({"max_iter": 3})
    with pytest.raises(TypeError, match="diagonal_damping: expected True or False, got 1"):
        SolverOptions(diagonal_damping=1)
