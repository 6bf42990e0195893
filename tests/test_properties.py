"""Property-based tests (hypothesis) across the public API and the geometry core.

* Input checks: whatever is passed as x1, x2, labels, sigma, method or options, ``fhgraph.estimate``
  (and ``estimate_homography``, ``fhgraph.metrics``, ``fundamental_from_cameras``) either returns a
  finite result or raises ValueError (DegenerateError included), TypeError or NotImplementedError
  with a message - never IndexError, KeyError, AttributeError, LinAlgError, ZeroDivisionError or a
  numpy warning (warnings are errors inside these tests).
* The geometry core's identities on random parameters: compatibility of both parameterizations,
  exact recovery by Algorithm 1, s^2 scaling of the Sampson errors under common similarities,
  the sign/scale convention of normalize_matrix, the analytic Sampson Jacobians.
* Random valid noise-free scenes are recovered exactly by every method.

Input classes that once crashed (complex or huge labels, coordinates beyond 1e12 px, ints beyond
the float range, warm starts of extreme scale, invalid matrices for the metrics) have their own
explicit tests at the end of the file; the strategies above leave those classes out.
"""

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, assume, event, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import fhgraph
from fhgraph import geometry as geo
from fhgraph import metrics
from fhgraph.api import GrossOutlierWarning
from fhgraph.geometry import parameterization as par
from fhgraph.simulate import simulate
from fhgraph.testing import matrix_central_difference

# derandomized and without an example database: the same examples on every run and machine, and
# nothing is written to the tree
SETTINGS = dict(deadline=None, derandomize=True, database=None,
                phases=[Phase.explicit, Phase.generate, Phase.shrink],
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much])
ALLOWED = (ValueError, TypeError, NotImplementedError)
# crashes, not input checks (LinAlgError is a ValueError subclass, so it is named first)
CRASHES = (np.linalg.LinAlgError, IndexError, KeyError, AttributeError, ZeroDivisionError, ArithmeticError)


def outcome(fn, *args, **kwargs):
    """fn(*args, **kwargs) with warnings as errors: the result, or the allowed exception it raised."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.simplefilter("ignore", GrossOutlierWarning)  # the documented warning on such data
        try:
            out = fn(*args, **kwargs)
            event(f"returned {type(out).__name__}")
            return out
        except CRASHES as exc:
            pytest.fail(f"{fn.__name__} crashed with {type(exc).__name__}: {exc}")
        except Warning as w:
            pytest.fail(f"{fn.__name__} emitted {type(w).__name__}: {w}")
        except ALLOWED as exc:
            assert str(exc).strip(), f"{type(exc).__name__} without a message"
            event(f"{type(exc).__name__}: {str(exc)[:40]}")
            return exc


# -- strategies ---------------------------------------------------------------------------------
COORD = st.one_of(st.floats(-1e6, 1e6), st.integers(-1000, 1000).map(float),
                  st.sampled_from([np.nan, np.inf, -np.inf, 0.0, 1.0]))
SHAPES = st.one_of(
    st.tuples(st.integers(0, 24), st.just(2)),
    st.tuples(st.integers(0, 12), st.just(1), st.just(2)),
    hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=5),
)


def elements_for(dtype):
    """Element strategies per dtype; float64 values stay within 1e6 px (see test_huge_coordinates_...)."""
    kind = np.dtype(dtype).kind
    if kind == "f" and np.dtype(dtype).itemsize == 8:
        return COORD
    if kind in "fiub":
        return hnp.from_dtype(np.dtype(dtype), allow_nan=True, allow_infinity=True) if kind == "f" else \
            hnp.from_dtype(np.dtype(dtype))
    if kind == "c":
        return st.one_of(st.complex_numbers(max_magnitude=1e6), st.just(complex(np.nan, 1.0)))
    if kind == "U":
        return st.text(alphabet="ab1.e-", max_size=3)
    return st.one_of(st.none(), COORD, st.text(max_size=2), st.lists(st.integers(), max_size=2))


POINT_DTYPES = [np.float64, np.float64, np.float64, np.float32, np.float16, np.int64, np.int32, np.uint8,
                np.bool_, np.complex128, object, "U3"]
# Python ints stay within the float range (beyond it: test_ints_beyond_the_float_range_are_value_errors)
OTHER = st.one_of(st.none(), st.integers(-10**18, 10**18), st.floats(), st.text(max_size=4), st.booleans(),
                  st.just({}), st.just({"a": 1}), st.just(object()), st.complex_numbers(),
                  st.lists(st.integers(-5, 5), max_size=4), st.just([[1.0, 2.0], [3.0]]))


@st.composite
def arrays_any(draw, dtypes, shape=None):
    dtype = draw(st.sampled_from(dtypes))
    shape = draw(SHAPES) if shape is None else shape
    return draw(hnp.arrays(np.dtype(dtype), shape, elements=elements_for(dtype)))


@st.composite
def float_points(draw, n):
    """(n, 2) finite float64 pixels, sometimes with one NaN or inf planted."""
    a = draw(hnp.arrays(np.float64, (n, 2), elements=st.floats(-1e6, 1e6)
                        | st.integers(-1000, 1000).map(float)))
    if n and draw(st.integers(0, 19)) == 7:
        a[draw(st.integers(0, n - 1)), draw(st.integers(0, 1))] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    return a


@st.composite
def points(draw, n=None):
    """Point arguments: mostly (n, 2) float arrays (to reach deep into the estimator), also anything."""
    kind = draw(st.sampled_from(["valid", "valid", "valid", "valid", "array", "list", "other"]))
    if kind == "valid":
        n = draw(st.integers(0, 24)) if n is None else n
        a = draw(float_points(n))
        return a[:, None, :] if draw(st.integers(0, 4)) == 0 else a
    if kind == "array":
        return draw(arrays_any(POINT_DTYPES))
    if kind == "list":
        return draw(st.lists(st.lists(COORD, min_size=1, max_size=3), max_size=10))
    return draw(OTHER)


@st.composite
def point_pair(draw):
    """(x1, x2): mostly well-formed (same N, float pixels) to reach the estimators, else anything."""
    if draw(st.integers(0, 9)) < 6:
        n = draw(st.integers(1, 24))
        x1 = draw(float_points(n))
        if draw(st.integers(0, 3)) == 0:
            return x1, x1 + draw(hnp.arrays(np.float64, x1.shape, elements=st.floats(-50, 50)))
        return x1, draw(float_points(n))
    x1 = draw(points())
    n = len(x1) if isinstance(x1, np.ndarray) and x1.ndim >= 1 else None
    return x1, draw(points(n) if n is not None and draw(st.booleans()) else points())


# labels: complex dtypes, uint64 and floats beyond int64 are left out (test_labels_complex_..., test_labels_huge_...)
LABEL_DTYPES = [np.int64, np.int32, np.int8, np.uint8, np.float64, np.float32, np.bool_, object, "U3"]


@st.composite
def blocks(draw, n):
    """(n,) labels: n_planes in 0..3 groups of about n / (n_planes + 1) points each and the rest -1, shuffled."""
    p = draw(st.integers(0, 3))
    lab = np.arange(n) % (p + 1) - 1
    ids = draw(st.permutations([0, 1, 2, 7])) if p else []
    lab = np.array([ids[v] if v >= 0 else -1 for v in lab], dtype=np.int64)
    return lab[np.array(draw(st.permutations(range(n))), dtype=int)] if n else lab


@st.composite
def labels_for(draw, n):
    """Labels for n points: mostly well-formed plane blocks, else anything."""
    if n is not None and draw(st.integers(0, 9)) < 6:
        lab = draw(blocks(n))
        return lab.astype(float) if draw(st.booleans()) else lab
    kind = draw(st.sampled_from(["blocks", "ints", "floats", "array", "list", "none", "other"]))
    length = draw(st.one_of(st.just(n), st.integers(0, 26))) if n is not None else draw(st.integers(0, 26))
    if kind == "blocks":
        lab = draw(blocks(length))
        return lab.astype(float) if draw(st.booleans()) else lab
    if kind == "ints":
        lo = draw(st.sampled_from([-1, -1, -3]))
        return draw(hnp.arrays(np.int64, length, elements=st.integers(lo, 2)))
    if kind == "floats":
        return draw(hnp.arrays(np.float64, length, elements=st.one_of(
            st.integers(-2, 2).map(float), st.floats(-3, 3), st.sampled_from([np.nan, np.inf, -np.inf]))))
    if kind == "array":
        dtype = draw(st.sampled_from(LABEL_DTYPES))
        kindc = np.dtype(dtype).kind
        elems = st.integers(-2, 3) if kindc == "i" else st.integers(0, 3) if kindc == "u" else elements_for(dtype)
        if kindc == "f":  # floats the dtype holds (Hypothesis 6.177 refuses float64 values for float32)
            width = 8 * np.dtype(dtype).itemsize
            elems = st.one_of(st.integers(-2, 2).map(float), st.floats(-3, 3, width=width), st.just(np.nan))
        shape = draw(st.one_of(st.just((length,)), hnp.array_shapes(min_dims=0, max_dims=2, max_side=4)))
        return draw(hnp.arrays(np.dtype(dtype), shape, elements=elems))
    if kind == "list":
        return draw(st.lists(st.integers(-2, 2), min_size=length, max_size=length))
    if kind == "none":
        return None
    return draw(OTHER)


SIGMAS = st.one_of(st.just(1.0), st.just(1.0), st.just(1.0), st.floats(), st.integers(-3, 3), st.just("estimate"),
                   st.text(max_size=3), st.none(), st.booleans(), st.complex_numbers(), st.just(np.float64(0.5)),
                   st.just(np.array(1.0)), st.just([1.0]))
METHODS = st.sampled_from(["joint"] * 4 + ["separate"] * 4 + ["linear"] * 4 + ["", "Joint", "lm", None, 0, ["joint"]])
FIELDS = ["max_iterations", "relative_tolerance", "absolute_tolerance", "error_tolerance", "lambda_initial",
          "lambda_factor", "lambda_lower_bound", "lambda_upper_bound", "diagonal_damping", "max_iter"]
OPTION_VALUES = st.one_of(st.integers(-3, 30), st.floats(), st.booleans(), st.none(), st.text(max_size=2))
OPTIONS = st.one_of(
    st.none(), st.none(), st.just(fhgraph.SolverOptions(max_iterations=20)),
    st.dictionaries(st.sampled_from(FIELDS), OPTION_VALUES, max_size=3),
    st.just({"max_iterations": 5}), st.just([("max_iterations", 5)]), st.integers(), st.text(max_size=3),
)


def assert_finite_result(r):
    assert isinstance(r, fhgraph.TwoViewResult)
    if r.F is None:  # documented: one homography holds the matches (labels=None), or a pure rotation (K)
        assert r.status in (fhgraph.Status.HOMOGRAPHY_ONLY, fhgraph.Status.ROTATION_ONLY), r.status
    else:
        assert np.all(np.isfinite(r.F)), r.F
    assert all(np.all(np.isfinite(H)) for H in r.H.values())
    assert np.isfinite(r.final_cost) and np.isfinite(r.initial_cost)
    assert np.all(np.isfinite(r.residuals))
    assert isinstance(r.status, fhgraph.Status)


def _on_a_line(x):
    sv = np.linalg.svd(x - x.mean(axis=0), compute_uv=False)
    return len(x) < 3 or sv[1] <= 1e-6 * max(sv[0], 1.0)


def _undetermined(x1, x2, labels=None):
    """Finite numeric matches that determine neither F nor a plane's H: a repeated match, the points of
    one view (nearly) on a line, or a plane whose points but one lie on a line; the exact cases raise
    DegenerateError (tests/test_degenerate.py), nearly-degenerate ones are left out of the fuzz."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            a, b = np.asarray(x1, dtype=float).reshape(-1, 2), np.asarray(x2, dtype=float).reshape(-1, 2)
    except Exception:  # not numeric: the library's checks handle it
        return False
    if len(a) != len(b) or len(a) < 2 or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return False
    if len(np.unique(np.hstack([a, b]), axis=0)) < len(a) or _on_a_line(a) or _on_a_line(b):
        return True
    try:
        lab = np.asarray(labels, dtype=float)
    except Exception:
        lab = None
    groups = [np.ones(len(a), bool)] if labels is None else []
    if lab is not None and lab.shape == (len(a),):
        groups += [lab == k for k in np.unique(lab[lab >= 0])]
    for m in groups:
        for x in (a[m], b[m]):
            if len(x) >= 4 and any(_on_a_line(np.delete(x, i, axis=0)) for i in range(len(x))):
                return True
    return False


# -- input checks -------------------------------------------------------------------------------
GOOD_SIGMAS = st.sampled_from([1.0, 1.0, 0.5, 2, "estimate", 1e-3, 1e3, np.float32(1.0)])
GOOD_METHODS = st.sampled_from(["joint", "separate", "linear"])
GOOD_OPTIONS = st.sampled_from([None, {"max_iterations": 20}, fhgraph.SolverOptions(max_iterations=10),
                                {"diagonal_damping": True, "max_iterations": 20}])


@settings(max_examples=150, **SETTINGS)
@given(pair=point_pair(), data=st.data())
def test_estimate_raises_only_value_type_or_not_implemented(pair, data):
    x1, x2 = pair
    n = len(x1) if isinstance(x1, np.ndarray) and x1.ndim >= 1 else None
    labels = data.draw(labels_for(n), label="labels")
    good = data.draw(st.integers(0, 19), label="mode") < 12  # well-formed sigma, method and options
    sigma = data.draw(GOOD_SIGMAS if good else SIGMAS, label="sigma")
    method = data.draw(GOOD_METHODS if good else METHODS, label="method")
    options = data.draw(GOOD_OPTIONS if good else OPTIONS, label="options")
    assume(not _undetermined(x1, x2, labels))
    out = outcome(fhgraph.estimate, x1, x2, labels, sigma=sigma, method=method, options=options)
    if not isinstance(out, Exception):
        assert_finite_result(out)


@settings(max_examples=80, **SETTINGS)
@given(data=st.data(), sigma=st.one_of(st.sampled_from([1.0] * 6 + [0.5, "estimate", 1e-300, 1e300, 3]), SIGMAS),
       method=st.sampled_from(["joint", "separate", "linear"]), parameterization=st.sampled_from(["reduced", "full"]),
       options=st.one_of(st.just({"max_iterations": 30}), OPTIONS))
def test_estimate_on_arbitrary_valid_looking_arrays(data, sigma, method, parameterization, options):
    """Well-formed points and labels with random (non-geometric) values, any sigma and options: a finite
    result or an allowed error."""
    n = data.draw(st.integers(1, 30), label="n")
    x1 = data.draw(hnp.arrays(np.float64, (n, 2), elements=st.floats(-500, 500), unique=True), label="x1")
    x2 = data.draw(hnp.arrays(np.float64, (n, 2), elements=st.floats(-500, 500), unique=True), label="x2")
    labels = data.draw(blocks(n), label="labels")
    assume(not _undetermined(x1, x2, labels))
    out = outcome(fhgraph.estimate, x1, x2, labels, sigma=sigma, method=method, parameterization=parameterization,
                  options=options)
    if not isinstance(out, Exception):
        assert_finite_result(out)


@settings(max_examples=100, **SETTINGS)
@given(pair=point_pair(), sigma=SIGMAS, options=OPTIONS,
       method=st.one_of(st.sampled_from(["lm", "linear"]), st.sampled_from(["lm", "linear"]), st.text(max_size=3),
                        st.none()),
       initial=st.one_of(st.none(), st.none(), arrays_any([np.float64, object, "U3"],
                                                          st.sampled_from([(3, 3), (2, 3), (9,)])), OTHER))
def test_estimate_homography_raises_only_value_or_type_errors(pair, sigma, options, method, initial):
    x1, x2 = pair
    assume(not _undetermined(x1, x2))
    out = outcome(fhgraph.estimate_homography, x1, x2, method=method, sigma=sigma, initial=initial,
                  options=options)
    if not isinstance(out, Exception):
        assert np.all(np.isfinite(out.H)) and np.isfinite(out.final_cost)
        assert np.all(np.isfinite(out.residuals))


# entries 0 or above 1e-100 in magnitude (see test_tiny_nonzero_matrices_are_normalized)
ENTRY = st.one_of(st.just(0.0), st.floats(1e-100, 10), st.floats(-10, -1e-100))
MATRIX = st.one_of(
    hnp.arrays(np.float64, (3, 3), elements=ENTRY),
    arrays_any([np.float64, np.int64, np.bool_, "U3"], st.sampled_from([(3, 3), (3, 4), (2, 2), (9,), ()])),
    OTHER,
)


@settings(max_examples=100, **SETTINGS)
@given(M=MATRIX, pair=point_pair(), which=st.sampled_from(["transfer_error", "epipolar_error", "compatibility"]))
def test_metrics_raise_only_value_or_type_errors(M, pair, which):
    """Exception types only: the metrics return NaN (with RuntimeWarnings) for zero, non-finite or empty
    input today, pinned by test_metrics_reject_invalid_input."""
    x1, x2 = pair
    fn = getattr(metrics, which)
    args = (M, M) if which == "compatibility" else (M, x1, x2)
    if which == "transfer_error":  # a (3,) H raises IndexError: test_metrics_reject_invalid_input[vector-H]
        try:
            assume(np.ndim(M) != 1)
        except ValueError:
            pass
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            out = fn(*args)
        except CRASHES as exc:
            pytest.fail(f"{which} crashed with {type(exc).__name__}: {exc}")
        except ALLOWED as exc:
            assert str(exc).strip()
        else:
            assert isinstance(out, float)


@settings(max_examples=60, **SETTINGS)
@given(F1=MATRIX, F2=MATRIX, size=st.one_of(st.just((512, 512)), st.tuples(st.floats(-10, 1e4), st.floats(-10, 1e4)),
                                             OTHER),
       samples=st.one_of(st.integers(-2, 200), st.floats(), st.text(max_size=2), st.booleans()),
       rng=st.one_of(st.integers(0, 10), st.none(), st.text(max_size=2)))
def test_zhang_distance_raises_only_value_or_type_errors(F1, F2, size, samples, rng):
    # image sizes stay below 1e4 px (see test_zhang_distance_huge_image_is_rejected)
    out = outcome(metrics.zhang_distance, F1, F2, size, samples=samples, rng=rng)
    if not isinstance(out, Exception):
        assert np.isfinite(out) and out >= 0


# finite entries only (NaN/inf and object arrays: test_fundamental_from_cameras_rejects_non_finite)
CAMERA = st.one_of(
    hnp.arrays(np.float64, (3, 4), elements=st.floats(-100, 100)),
    hnp.arrays(np.float64, st.sampled_from([(4, 3), (3, 3), (12,), ()]), elements=st.floats(-100, 100)),
    hnp.arrays(np.int64, st.sampled_from([(3, 4), (2, 4)]), elements=st.integers(-10**6, 10**6)),
    st.just(np.full((3, 4), "a")), st.just(np.ones((3, 4), bool)),
    OTHER,
)


@settings(max_examples=100, **SETTINGS)
@given(P1=CAMERA, P2=CAMERA)
def test_fundamental_from_cameras_raises_only_value_or_type_errors(P1, P2):
    # cameras of rank < 3 or with a shared centre: test_fundamental_from_cameras_rejects_degenerate_cameras
    for P in (P1, P2):
        if isinstance(P, np.ndarray) and P.dtype.kind in "fiub" and P.shape == (3, 4):
            assume(np.linalg.matrix_rank(P) == 3)
    if all(isinstance(P, np.ndarray) and P.shape == (3, 4) and P.dtype.kind in "fiub" for P in (P1, P2)):
        C1 = np.linalg.svd(P1.astype(float))[2][-1]
        assume(np.linalg.norm(P2 @ C1) > 1e-6 * np.linalg.norm(P2))
    out = outcome(geo.fundamental_from_cameras, P1, P2)
    if not isinstance(out, Exception):
        assert out.shape == (3, 3) and np.all(np.isfinite(out))
        assert np.linalg.norm(out) == pytest.approx(1.0)


# -- geometry core ------------------------------------------------------------------------------
def well_conditioned(F, Hs):
    """F of rank 2 with sigma_2 / sigma_1 > 1e-3 and H_k with sigma_3 / sigma_1 > 1e-3, H^T F not tiny."""
    s = np.linalg.svd(F, compute_uv=False)
    if not s[0] > 0 or s[1] / s[0] < 1e-3:
        return False
    for H in Hs:
        t = np.linalg.svd(H, compute_uv=False)
        if not t[0] > 0 or t[2] / t[0] < 1e-3:
            return False
    return True


def same_up_to_scale(M, N):
    M, N = M / np.linalg.norm(M), N / np.linalg.norm(N)
    return min(np.abs(M - N).max(), np.abs(M + N).max())


@st.composite
def parameters(draw):
    """Random reduced-form parameters (e2, R, [v_k], j): normal draws from a hypothesis-chosen seed,
    each block scaled by its own factor in [1e-3, 1e3]."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))

    def block(size):
        return draw(st.floats(1e-3, 1e3)) * rng.normal(size=size)

    e, R = block(3), block(6)
    vs = [block(3) for _ in range(draw(st.integers(0, 3)))]
    return e, R, vs, draw(st.integers(0, 2))


@settings(max_examples=100, **SETTINGS)
@given(p=parameters(), A_scale=st.floats(1e-3, 1e3), seed=st.integers(0, 2**32 - 1))
def test_reduced_and_full_parameterizations_are_always_compatible(p, A_scale, seed):
    e, R, vs, j = p
    F = par.reduced_F(e, R, j)
    Hs = [par.reduced_H(e, R, v, j) for v in vs]
    assume(well_conditioned(F, Hs))
    for H in Hs:
        assert metrics.compatibility(H, F) < 1e-10
    assert np.linalg.norm(F.T @ e) < 1e-12 * np.linalg.norm(F) * np.linalg.norm(e)
    # the full form with the same F and H (reduced_to_full, with a unit e2 as Algorithm 1 gives it;
    # other norms: test_reduced_to_full_keeps_H_for_a_non_unit_epipole)
    u = e / np.linalg.norm(e)
    Fu, Hu = par.reduced_F(u, R, j), [par.reduced_H(u, R, v, j) for v in vs]
    Af, vbars = par.reduced_to_full(u, R, vs, j)
    np.testing.assert_allclose(par.full_F(u, Af), Fu, atol=1e-12 * np.abs(Fu).max())
    np.testing.assert_allclose(u @ Af.reshape(3, 3), 0, atol=1e-12 * np.abs(Af).max())
    for vb, H in zip(vbars, Hu):
        np.testing.assert_allclose(par.full_H(u, Af, vb), H, atol=1e-12 * np.abs(H).max())
    # and with an arbitrary A
    A = A_scale * np.random.default_rng(seed).normal(size=9)
    Ff, Hf = par.full_F(e, A), [par.full_H(e, A, v) for v in vs]
    assume(well_conditioned(Ff, Hf))
    for H in Hf:
        assert metrics.compatibility(H, Ff) < 1e-10


@settings(max_examples=100, **SETTINGS)
@given(p=parameters(), scales=st.lists(st.floats(0.01, 100) | st.floats(-100, -0.01), min_size=4, max_size=4))
def test_algorithm1_recovers_F_and_H_exactly_from_compatible_matrices(p, scales):
    e, R, vs, j = p
    F = par.reduced_F(e, R, j)
    Hs = [par.reduced_H(e, R, v, j) for v in vs]
    assume(well_conditioned(F, Hs))
    e_, j_, R_, vs_ = par.algorithm1(scales[0] * F, [c * H for c, H in zip(scales[1:], Hs)])
    assert j_ == int(np.argmax(np.abs(e_)))
    assert same_up_to_scale(e_, e) < 1e-9
    assert np.linalg.norm(par.embed_R(R_, j_)) == pytest.approx(1.0)
    assert same_up_to_scale(par.reduced_F(e_, R_, j_), F) < 1e-8
    assert len(vs_) == len(Hs)
    for v_, H in zip(vs_, Hs):
        assert same_up_to_scale(par.reduced_H(e_, R_, v_, j_), H) < 1e-8


def similarity(s, angle, t):
    c, d = np.cos(angle), np.sin(angle)
    return np.array([[s * c, -s * d, t[0]], [s * d, s * c, t[1]], [0.0, 0.0, 1.0]])


def apply(T, x):
    y = geo.to_homogeneous(x) @ T.T
    return y[:, :2] / y[:, 2:]


@settings(max_examples=100, **SETTINGS)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 12), spread=st.floats(1.0, 300.0),
       s=st.floats(1e-2, 1e2), t1=hnp.arrays(np.float64, 2, elements=st.floats(-300, 300)),
       t2=hnp.arrays(np.float64, 2, elements=st.floats(-300, 300)), a1=st.floats(-np.pi, np.pi),
       a2=st.floats(-np.pi, np.pi))
def test_sampson_errors_scale_by_s_squared_under_a_common_similarity(seed, n, spread, s, t1, t2, a1, a2):
    g = np.random.default_rng(seed)
    F = g.normal(size=(3, 3))
    H = g.normal(size=(3, 3)) + 3.0 * np.eye(3)
    x, x2 = spread * g.uniform(-1, 1, (n, 2)), spread * g.uniform(-1, 1, (n, 2))
    # Sampson errors well defined: no (nearly) vanishing denominators, judged in a frame of unit spread
    S = np.diag([1 / spread, 1 / spread, 1.0])
    Fu, Hu = S @ F @ S, np.linalg.inv(S) @ H @ S
    l2, l1 = geo.to_homogeneous(x / spread) @ Fu.T, geo.to_homogeneous(x2 / spread) @ Fu
    assume(np.all((l2[:, :2] ** 2).sum(1) + (l1[:, :2] ** 2).sum(1) > 1e-6 * np.linalg.norm(Fu) ** 2))
    assume(np.all(np.abs(geo.to_homogeneous(x / spread) @ Hu[2]) > 1e-3 * np.linalg.norm(Hu)))
    # F: any common similarity (the rotations may differ between the images); translations of the
    # size of the points' spread
    T1, T2 = similarity(s, a1, s * t1 * spread / 300), similarity(s, a2, s * t2 * spread / 300)
    y1, y2 = apply(T1, x), apply(T2, x2)
    Fn = np.linalg.inv(T2).T @ F @ np.linalg.inv(T1)
    sf = geo.sampson_F(F, x, x2)
    np.testing.assert_allclose(geo.sampson_F(Fn, y1, y2), s**2 * sf, rtol=1e-6, atol=1e-12 * s**2 * spread**2)
    # H: translations and the common scale (the transforms fhgraph normalizes with)
    T1, T2 = similarity(s, 0.0, s * t1 * spread / 300), similarity(s, 0.0, s * t2 * spread / 300)
    y1, y2 = apply(T1, x), apply(T2, x2)
    Hn = T2 @ H @ np.linalg.inv(T1)
    np.testing.assert_allclose(geo.sampson_H(Hn, y1, y2), s**2 * geo.sampson_H(H, x, x2), rtol=1e-6,
                               atol=1e-12 * s**2 * spread**2)
    # and common_scale_transforms is such a pair
    C1, C2, c = geo.common_scale_transforms(x, x2)
    assert C1[0, 0] == C1[1, 1] == C2[0, 0] == C2[1, 1] == c and C1[0, 1] == C2[0, 1] == 0


@settings(max_examples=150, **SETTINGS)
@given(M=hnp.arrays(np.float64, (3, 3), elements=st.floats(-1e6, 1e6)), c=st.floats(1e-6, 1e6),
       sign=st.sampled_from([1.0, -1.0]))
def test_normalize_matrix_is_idempotent_and_fixes_sign_and_scale(M, c, sign):
    assume(np.abs(M).max() > 1e-3)
    a = np.sort(np.abs(M).ravel())
    assume(a[-1] - a[-2] > 1e-6 * a[-1])  # a unique entry of largest magnitude
    N = geo.normalize_matrix(M)
    assert np.linalg.norm(N) == pytest.approx(1.0, abs=1e-12)
    assert N.ravel()[np.argmax(np.abs(N))] > 0
    np.testing.assert_allclose(geo.normalize_matrix(N), N, atol=1e-15)
    np.testing.assert_allclose(geo.normalize_matrix(sign * c * M), N, atol=1e-12)
    v = geo.normalize_vector(M[0] + 1e-3)
    assert np.linalg.norm(v) == pytest.approx(1.0) and v[np.argmax(np.abs(v))] > 0


@pytest.mark.parametrize("bad", [0.0, np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("where", [0, 5, 8])
def test_normalize_matrix_rejects_zero_and_non_finite_matrices(bad, where):
    M = np.zeros(9) if bad == 0.0 else np.linspace(-2.0, 1.0, 9)  # a NaN or inf entry anywhere
    M[where] = bad
    with pytest.raises(ValueError, match="finite non-zero"):
        geo.normalize_matrix(M.reshape(3, 3))


@settings(max_examples=100, **SETTINGS)
@given(F=hnp.arrays(np.float64, (3, 3), elements=st.floats(-3, 3)),
       x=hnp.arrays(np.float64, st.tuples(st.integers(1, 10), st.just(4)), elements=st.floats(-3, 3)))
def test_epipolar_residual_jacobian_matches_central_differences(F, x):
    x1, x2 = x[:, :2], x[:, 2:]
    Fx1, Ftx2 = geo.to_homogeneous(x1) @ F.T, geo.to_homogeneous(x2) @ F
    g = Fx1[:, 0] ** 2 + Fx1[:, 1] ** 2 + Ftx2[:, 0] ** 2 + Ftx2[:, 1] ** 2
    assume(np.all(g > 0.1))
    r, J = geo.epipolar_residuals(F, x1, x2, jacobian=True)
    assert r.shape == (len(x1),) and J.shape == (len(x1), 9)
    Jn = matrix_central_difference(lambda M: geo.epipolar_residuals(M, x1, x2), F, 1e-6)
    np.testing.assert_allclose(J, Jn, rtol=1e-5, atol=1e-6 * (1 + np.abs(J).max()))


@settings(max_examples=100, **SETTINGS)
@given(H=hnp.arrays(np.float64, (3, 3), elements=st.floats(-3, 3)),
       x=hnp.arrays(np.float64, st.tuples(st.integers(1, 10), st.just(4)), elements=st.floats(-3, 3)))
def test_homography_residual_jacobian_matches_central_differences(H, x):
    x1, x2 = x[:, :2], x[:, 2:]
    # the whitening 2x2 J J^T of (15) well away from singular
    h3 = geo.to_homogeneous(x1) @ H[2]
    u, v = x2[:, 0], x2[:, 1]
    p = np.stack([v * H[2, 0] - H[1, 0], v * H[2, 1] - H[1, 1]], 1)
    q = np.stack([H[0, 0] - u * H[2, 0], H[0, 1] - u * H[2, 1]], 1)
    a = (p**2).sum(1) + h3**2
    c = (q**2).sum(1) + h3**2
    b = (p * q).sum(1)
    assume(np.all(a > 0.1) and np.all(c - b * b / a > 0.1))
    r, J = geo.homography_residuals(H, x1, x2, jacobian=True)
    assert r.shape == (len(x1), 2) and J.shape == (len(x1), 2, 9)
    Jn = matrix_central_difference(lambda M: geo.homography_residuals(M, x1, x2), H, 1e-6)
    np.testing.assert_allclose(J, Jn, rtol=1e-5, atol=1e-6 * (1 + np.abs(J).max()))


# -- random valid scenes ------------------------------------------------------------------------
@st.composite
def scenes(draw):
    n_planes = draw(st.integers(0, 3))
    low = {0: 8, 1: 2}.get(n_planes, 0)
    return dict(n_planes=n_planes, off_plane_points=draw(st.integers(low, 20)),
                points_per_plane=draw(st.integers(6, 20)), motion=draw(st.sampled_from(["general", "sideways"])),
                rng=draw(st.integers(0, 2**32 - 1)))


@settings(max_examples=60, **SETTINGS)
@given(spec=scenes(), how=st.sampled_from([("joint", "reduced"), ("joint", "full"), ("separate", "reduced"),
                                           ("linear", "reduced")]))
def test_random_noise_free_scenes_are_recovered_exactly(spec, how):
    sc = simulate(spec.pop("n_planes"), sigma=0.0, **spec)
    method, parameterization = how
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=method, parameterization=parameterization)
    assert metrics.epipolar_error(r.F, sc.x1_true, sc.x2_true) < 1e-6
    assert sorted(r.H) == sorted(sc.H)
    for k, H in r.H.items():
        m = sc.labels == k
        assert metrics.transfer_error(H, sc.x1_true[m], sc.x2_true[m]) < 1e-6
    if method == "joint":
        assert all(metrics.compatibility(H, r.F) < 1e-10 for H in r.H.values())
        assert r.status == fhgraph.Status.CONVERGED


# -- input classes that once crashed (fixed; kept as regression tests) ------------------------------
def test_labels_complex_dtype_is_a_type_error():
    sc = simulate(1, sigma=0.5, rng=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(TypeError, match="labels"):
            fhgraph.estimate(sc.x1, sc.x2, sc.labels + 0.5j)


@pytest.mark.parametrize("labels", [np.full(40, 1e20), np.full(40, 2**63, dtype=np.uint64)],
                         ids=["float-1e20", "uint64-2**63"])
def test_labels_huge_values_are_reported_as_passed(labels):
    sc = simulate(1, sigma=0.5, rng=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="labels") as exc:
            fhgraph.estimate(sc.x1, sc.x2, labels)
    assert "-9223372036854775808" not in str(exc.value)


@pytest.mark.parametrize("method", ["joint", "separate", "linear"])
def test_huge_coordinates_give_a_value_error_not_linalg_error(method):
    sc = simulate(1, sigma=0.5, rng=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            r = fhgraph.estimate(sc.x1 * 1e200, sc.x2 * 1e200, sc.labels, method=method)
        except np.linalg.LinAlgError:
            raise
        except ValueError as exc:
            assert "x1" in str(exc)
        else:
            assert np.all(np.isfinite(r.F))


def test_estimate_homography_huge_coordinates_give_a_value_error():
    sc = simulate(1, sigma=0.5, rng=1)
    m = sc.labels == 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            fhgraph.estimate_homography(sc.x1[m] * 1e200, sc.x2[m] * 1e200)
        except np.linalg.LinAlgError:
            raise
        except ValueError as exc:
            assert "x1" in str(exc)


@pytest.mark.parametrize("case", ["estimate-sigma", "estimate_homography-sigma", "estimate-initial-F",
                                  "estimate_homography-initial", "zhang_distance-F1"])
def test_ints_beyond_the_float_range_are_value_errors(case):
    sc = simulate(1, sigma=0.5, rng=1)
    big = 10**400
    call = {
        "estimate-sigma": lambda: fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=big),
        "estimate_homography-sigma": lambda: fhgraph.estimate_homography(sc.x1, sc.x2, sigma=big),
        "estimate-initial-F": lambda: fhgraph.estimate(sc.x1, sc.x2, sc.labels, initial={"F": big}),
        "estimate_homography-initial": lambda: fhgraph.estimate_homography(sc.x1, sc.x2, initial=big),
        "zhang_distance-F1": lambda: metrics.zhang_distance(big, sc.F, (512, 512)),
    }[case]
    with pytest.raises((ValueError, TypeError)):
        call()


@pytest.mark.parametrize("part", ["F", "H"])
@pytest.mark.parametrize("scale", [1e-200, 1e200])
@pytest.mark.parametrize("method", ["joint", "separate", "linear"])
def test_initial_of_any_scale_is_accepted(method, scale, part):
    sc = simulate(1, sigma=0.5, rng=1)
    initial = {"F": scale * sc.F} if part == "F" else {"H": {0: scale * sc.H[0]}}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=method, initial=initial)
    assert_finite_result(r)


@pytest.mark.parametrize("case", ["zero-H", "nan-F", "complex-H", "empty-points", "object-points",
                                  "compatibility-zero", "vector-H", "compatibility-vectors"])
def test_metrics_reject_invalid_input(case):
    sc = simulate(1, sigma=0.0, rng=1)
    m = sc.labels == 0
    x1, x2, H, F = sc.x1[m], sc.x2[m], sc.H[0], sc.F
    call = {
        "zero-H": lambda: metrics.transfer_error(np.zeros((3, 3)), x1, x2),
        "nan-F": lambda: metrics.epipolar_error(np.full((3, 3), np.nan), x1, x2),
        "complex-H": lambda: metrics.transfer_error(H * 1j, x1, x2),
        "empty-points": lambda: metrics.epipolar_error(F, np.zeros((0, 2)), np.zeros((0, 2))),
        "object-points": lambda: metrics.transfer_error(H, np.array([[None, None]]), np.array([[1.0, 2.0]])),
        "compatibility-zero": lambda: metrics.compatibility(np.zeros((3, 3)), F),
        "vector-H": lambda: metrics.transfer_error(np.ones(3), x1, x2),  # IndexError today
        "compatibility-vectors": lambda: metrics.compatibility(np.ones(3), np.ones(3)),  # returns 2.0
    }[case]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises((ValueError, TypeError)) as exc:
            call()
    assert not isinstance(exc.value, np.linalg.LinAlgError)
    assert not isinstance(exc.value, Warning)


@pytest.mark.parametrize("P1", [np.full((3, 4), np.nan), np.full((3, 4), np.inf), np.array([[None] * 4] * 3)],
                         ids=["nan", "inf", "object"])
def test_fundamental_from_cameras_rejects_non_finite(P1):
    P2 = simulate(1, sigma=0.0, rng=1).P2
    with pytest.raises((ValueError, TypeError)) as exc:
        geo.fundamental_from_cameras(P1, P2)
    assert not isinstance(exc.value, np.linalg.LinAlgError)
    assert "P1" in str(exc.value)


@pytest.mark.parametrize("case", ["zero-P2", "same-centre"])
def test_fundamental_from_cameras_rejects_degenerate_cameras(case):
    sc = simulate(1, sigma=0.0, rng=1)
    P1 = sc.P1
    P2 = np.zeros((3, 4)) if case == "zero-P2" else np.diag([2.0, 1.0, 1.0]) @ sc.P1  # rotation/zoom about C1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError) as exc:
            geo.fundamental_from_cameras(P1, P2)
    assert not isinstance(exc.value, Warning)


def test_reduced_to_full_keeps_H_for_a_non_unit_epipole():
    e, R, v, j = np.array([0.3, -0.2, 1.5]), np.array([1.0, 0.2, -0.3, 0.1, 0.9, 0.4]), np.array([0.5, -1.0, 2.0]), 2
    A, (vbar,) = par.reduced_to_full(e, R, [v], j)
    u = e / np.linalg.norm(e)
    assert same_up_to_scale(par.full_F(u, A), par.reduced_F(e, R, j)) < 1e-12
    assert same_up_to_scale(par.full_H(u, A, vbar), par.reduced_H(e, R, v, j)) < 1e-12


@pytest.mark.parametrize("which", ["normalize_matrix", "zhang_distance"])
def test_tiny_nonzero_matrices_are_normalized(which):
    F = simulate(1, sigma=0.0, rng=1).F
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        if which == "normalize_matrix":
            np.testing.assert_allclose(geo.normalize_matrix(1e-200 * F), geo.normalize_matrix(F), atol=1e-12)
        else:
            assert metrics.zhang_distance(1e-200 * F, F, (512, 512), samples=100, rng=0) < 1e-9


def test_zhang_distance_huge_image_is_rejected():
    F = simulate(1, sigma=0.0, rng=1).F
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            d = metrics.zhang_distance(F, F, (1e300, 1e300), samples=10, rng=0)
        except ValueError:
            return
    assert np.isfinite(d)


# -- plane detection on arbitrary point sets -------------------------------------------------------

@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(1, 60), dup=st.integers(0, 10), seed=st.integers(0, 2**16),
       labelling=st.sampled_from(["energy", "nearest"]))
def test_detect_planes_gives_valid_labels_for_any_point_set(n, dup, seed, labelling):
    """Random matches (some duplicated, some on one homography): labels of the right shape, -1 or
    planes numbered 0, 1, ... by decreasing size, each with at least min_points matches; no exception."""
    g = np.random.default_rng(seed)
    x1 = g.uniform(-300, 300, (n, 2))
    H = np.eye(3) + 0.05 * g.normal(size=(3, 3))
    y = np.column_stack([x1, np.ones(n)]) @ H.T
    x2 = y[:, :2] / y[:, 2:3]
    x2[n // 2:] = g.uniform(-300, 300, (n - n // 2, 2))  # half of them wrong
    if dup:
        k = g.integers(0, n, dup)
        x1, x2 = np.vstack([x1, x1[k]]), np.vstack([x2, x2[k]])
    labels = fhgraph.detect_planes(x1, x2, sigma=1.0, rng=seed, options={"labelling": labelling})
    assert labels.shape == (len(x1),) and labels.dtype == np.int64
    assert labels.min() >= -1
    sizes = np.bincount(labels[labels >= 0]) if (labels >= 0).any() else np.zeros(0, int)
    assert np.all(sizes >= 8)
    assert np.all(np.diff(sizes) <= 0)
