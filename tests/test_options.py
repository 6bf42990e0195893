import numpy as np
import pytest

import fhgraph
from fhgraph.options import SolverOptions, as_options
from fhgraph.simulate import simulate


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
