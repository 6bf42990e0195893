"""Input checking (fhgraph/_checks.py), through the public functions that use it.

Misuse raises ValueError or TypeError whose message names the argument and what was expected.
"""

import numpy as np
import pytest

import fhgraph
from fhgraph import _checks as chk
from fhgraph.simulate import simulate


@pytest.fixture(scope="module")
def sc():
    return simulate(2, sigma=0.5, points_per_plane=20, off_plane_points=20, rng=0)


def raises(exc_type, message, f, *args, **kwargs):
    """f(*args, **kwargs) raises exactly exc_type (not a subclass) with this message."""
    with pytest.raises(exc_type) as info:
        f(*args, **kwargs)
    assert type(info.value) is exc_type
    assert str(info.value) == message


# -- points (check_points, check_pair) --------------------------------------------------------------

@pytest.mark.parametrize("name", ["x1", "x2"])
@pytest.mark.parametrize("bad,exc,message", [
    (None, TypeError, "{}: expected an (N, 2) array of pixel coordinates, got NoneType"),
    ("points", TypeError, "{}: expected an (N, 2) array of pixel coordinates, got str"),
    (np.array([["a", "b"]] * 60), TypeError, "{}: expected a numeric (N, 2) array, got dtype <U1"),
    (np.ones((60, 2), complex), TypeError, "{}: expected real coordinates, got dtype complex128"),
    (np.ones((60, 2), "m8[s]"), TypeError, "{}: expected real coordinates, got dtype timedelta64[s]"),
    (np.ones((60, 3)), ValueError, "{}: expected shape (N, 2) or (N, 1, 2), got (60, 3)"),
    (np.ones((60, 2, 1)), ValueError, "{}: expected shape (N, 2) or (N, 1, 2), got (60, 2, 1)"),
    (np.ones(120), ValueError, "{}: expected shape (N, 2) or (N, 1, 2), got (120,)"),
    (np.full((60, 2), 2e12), ValueError, "{}: expected pixel coordinates of magnitude below 1e12, got 2e+12"),
])
def test_bad_points_name_the_argument(sc, name, bad, exc, message):
    x = {"x1": sc.x1, "x2": sc.x2}
    x[name] = bad
    raises(exc, message.format(name), fhgraph.estimate, x["x1"], x["x2"], sc.labels)


def test_non_finite_points_name_the_rows(sc):
    x2 = sc.x2.copy()
    x2[[3, 17], 0] = np.nan
    x2[40, 1] = -np.inf
    raises(ValueError, "x2: expected finite coordinates, got NaN or inf in rows [3, 17, 40]",
           fhgraph.estimate, sc.x1, x2, sc.labels)
    x1 = np.full((30, 2), np.nan)
    with pytest.raises(ValueError) as info:
        fhgraph.estimate(x1, sc.x2[:30], sc.labels[:30])
    assert str(info.value).endswith("in rows [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]")  # the first ten


def test_opencv_layout_and_dtype_give_the_same_estimate(sc):
    # (N, 1, 2) float32 and int are converted to (N, 2) float64: the same points, the same estimate
    ref = fhgraph.estimate(sc.x1.astype(np.float32).astype(float), sc.x2.astype(np.float32).astype(float), sc.labels)
    r = fhgraph.estimate(sc.x1[:, None, :].astype(np.float32), sc.x2[:, None, :].astype(np.float32), sc.labels)
    np.testing.assert_array_equal(r.F, ref.F)
    xi1, xi2 = np.round(sc.x1).astype(np.int32), np.round(sc.x2).astype(np.int32)
    ri = fhgraph.estimate(xi1, xi2, sc.labels)
    np.testing.assert_array_equal(ri.F, fhgraph.estimate(xi1.astype(float), xi2.astype(float), sc.labels).F)


def test_pair_lengths_and_empty_pair(sc):
    raises(ValueError, "x1 and x2: expected the same number of points, got 60 and 59",
           fhgraph.estimate, sc.x1, sc.x2[:-1], sc.labels)
    raises(ValueError, "x1, x2: expected at least one point match, got none",
           fhgraph.estimate, np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, int))
    raises(ValueError, "x1, x2: expected at least one point match, got none",
           fhgraph.detect_planes, np.zeros((0, 1, 2)), np.zeros((0, 1, 2)))


# -- labels (check_labels) --------------------------------------------------------------------------

@pytest.mark.parametrize("bad,exc,message", [
    ("0", TypeError, "labels: expected an (N,) array of integers, got str"),
    (3, TypeError, "labels: expected an (N,) array of integers, got int"),
    (np.zeros(60, bool), TypeError, "labels: expected integers (-1 or plane ids >= 0), got dtype bool"),
    (np.zeros(60, complex), TypeError, "labels: expected integers (-1 or plane ids >= 0), got dtype complex128"),
    (np.array(["0"] * 60), TypeError, "labels: expected integers (-1 or plane ids >= 0), got dtype <U1"),
    (np.zeros(59, int), ValueError, "labels: expected shape (60,), one label per point, got (59,)"),
    (np.zeros((60, 1), int), ValueError, "labels: expected shape (60,), one label per point, got (60, 1)"),
    (np.r_[np.full(58, -1.0), 0.5, np.nan], ValueError,
     "labels: expected integral values (-1 or plane ids >= 0), got [0.5, nan]"),
    (np.r_[np.full(58, -1), -3, -7], ValueError,
     "labels: expected -1 (no plane), -2 (outlier) or plane ids >= 0, got [-7, -3]"),
    (np.r_[np.full(59, -1), 2**62 + 1], ValueError, f"labels: expected plane ids below 2**62, got [{2**62 + 1}]"),
])
def test_bad_labels_name_the_argument(sc, bad, exc, message):
    raises(exc, message, fhgraph.estimate, sc.x1, sc.x2, bad)


def test_integral_float_labels_and_lists_are_accepted(sc):
    ref = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    for labels in (sc.labels.astype(float), sc.labels.tolist(), sc.labels.astype(np.int8)):
        r = fhgraph.estimate(sc.x1, sc.x2, labels)
        np.testing.assert_array_equal(r.F, ref.F)
        assert r.labels.dtype == np.int64
        np.testing.assert_array_equal(r.labels, sc.labels)


# -- sigma (check_sigma) ----------------------------------------------------------------------------

@pytest.mark.parametrize("bad,exc,message", [
    ("half", ValueError, "sigma: expected a positive number of pixels or 'estimate', got 'half'"),
    (True, TypeError, "sigma: expected a positive number of pixels, got bool"),
    (None, TypeError, "sigma: expected a positive number of pixels, got NoneType"),
    (1j, TypeError, "sigma: expected a positive number of pixels, got complex"),
    (0.0, ValueError, "sigma: expected a positive finite number of pixels, got 0.0"),
    (-1, ValueError, "sigma: expected a positive finite number of pixels, got -1"),
    (np.inf, ValueError, "sigma: expected a positive finite number of pixels, got inf"),
    (np.nan, ValueError, "sigma: expected a positive finite number of pixels, got nan"),
])
def test_bad_sigma_names_the_argument(sc, bad, exc, message):
    raises(exc, message, fhgraph.estimate, sc.x1, sc.x2, sc.labels, sigma=bad)


def test_estimate_is_not_a_sigma_where_it_is_not_allowed(sc):
    # detect_planes needs a noise level: the string is refused without offering it
    raises(ValueError, "sigma: expected a positive number of pixels, got 'estimate'",
           fhgraph.detect_planes, sc.x1, sc.x2, sigma="estimate")


def test_huge_integer_sigma_is_a_value_error_not_an_overflow(sc):
    with pytest.raises(ValueError, match=r"^sigma: expected a positive finite number of pixels"):
        fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=10**400)


def test_numpy_sigma_is_a_number(sc):
    ref = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=0.5)
    for s in (np.float32(0.5), np.float64(0.5)):
        r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=s)
        assert type(r.sigma) is float and r.sigma == 0.5
        np.testing.assert_array_equal(r.F, ref.F)


# -- integers and choices (check_int, check_choice) -------------------------------------------------

@pytest.mark.parametrize("kwargs,exc,message", [
    ({"min_points": 3}, ValueError, "min_points: expected an int >= 4, got 3"),
    ({"min_points": 8.0}, TypeError, "min_points: expected an int, got float 8.0"),
    ({"min_points": True}, TypeError, "min_points: expected an int, got bool True"),
    ({"max_planes": 0}, ValueError, "max_planes: expected an int >= 1, got 0"),
    ({"max_planes": "2"}, TypeError, "max_planes: expected an int, got str '2'"),
])
def test_bad_integers_name_the_argument(sc, kwargs, exc, message):
    raises(exc, message, fhgraph.detect_planes, sc.x1, sc.x2, sigma=0.5, rng=0, **kwargs)


def test_numpy_integers_are_integers(sc):
    a = fhgraph.detect_planes(sc.x1, sc.x2, sigma=0.5, rng=0, min_points=np.int64(8), max_planes=np.int32(1))
    b = fhgraph.detect_planes(sc.x1, sc.x2, sigma=0.5, rng=0, min_points=8, max_planes=1)
    np.testing.assert_array_equal(a, b)
    assert a.max() <= 0  # max_planes=1 was obeyed


@pytest.mark.parametrize("arg,bad", [("method", "SIMU"), ("method", "Joint"), ("method", None),
                                     ("parameterization", "minimal"), ("parameterization", 2)])
def test_bad_choices_list_the_choices(sc, arg, bad):
    choices = {"method": "'joint', 'separate', 'linear'", "parameterization": "'reduced', 'full'"}[arg]
    raises(ValueError, f"{arg}: expected one of {choices}, got {bad!r}",
           fhgraph.estimate, sc.x1, sc.x2, sc.labels, **{arg: bad})


# -- 3x3 matrices (check_matrix3) -------------------------------------------------------------------

@pytest.mark.parametrize("bad,exc,message", [
    (np.eye(4), ValueError, "initial['F']: expected shape (3, 3), got (4, 4)"),
    (np.ones(9), ValueError, "initial['F']: expected shape (3, 3), got (9,)"),
    (np.zeros((3, 3)), ValueError, "initial['F']: expected a finite non-zero (3, 3) matrix"),
    (np.diag([1.0, np.nan, 1.0]), ValueError, "initial['F']: expected a finite non-zero (3, 3) matrix"),
    (np.diag([1.0, np.inf, 1.0]), ValueError, "initial['F']: expected a finite non-zero (3, 3) matrix"),
    ([[10**400] * 3] * 3, ValueError, "initial['F']: expected a finite non-zero (3, 3) matrix"),
    (1j * np.eye(3), TypeError, "initial['F']: expected a real (3, 3) matrix, got complex values"),
    ("F", TypeError, "initial['F']: expected a (3, 3) numeric matrix, got str"),
    ([[1, 2, 3], [4, 5]], TypeError, "initial['F']: expected a (3, 3) numeric matrix, got list"),
])
def test_bad_matrices_name_the_argument(sc, bad, exc, message):
    raises(exc, message, fhgraph.estimate, sc.x1, sc.x2, sc.labels, initial={"F": bad})


def test_bad_homography_warm_start_names_its_plane(sc):
    raises(ValueError, "initial['H'][1]: expected a finite non-zero (3, 3) matrix",
           fhgraph.estimate, sc.x1, sc.x2, sc.labels, initial={"H": {1: np.zeros((3, 3))}})
    raises(ValueError, "F: expected shape (3, 3), got (2, 2)", fhgraph.detect_planes, sc.x1, sc.x2, F=np.eye(2))


@pytest.mark.parametrize("scale", [1e-200, -3.0, 1e200])
def test_warm_start_matrices_are_up_to_scale(sc, scale):
    # F and H are defined up to scale: any non-zero multiple is the same warm start, even one whose
    # norm would under- or overflow
    ref = fhgraph.estimate(sc.x1, sc.x2, sc.labels, initial={"F": sc.F, "H": {0: sc.H[0]}})
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, initial={"F": scale * sc.F, "H": {0: scale * sc.H[0]}})
    np.testing.assert_allclose(r.F, ref.F, atol=1e-12)
    np.testing.assert_allclose(r.H[0], ref.H[0], atol=1e-12)


# -- random generators (as_rng) ---------------------------------------------------------------------

@pytest.mark.parametrize("bad", [1.5, "0", np.random.RandomState(0), [0]])
def test_bad_rng_names_the_argument(sc, bad):
    message = f"rng: expected a numpy.random.Generator, an int seed or None, got {type(bad).__name__}"
    raises(TypeError, message, fhgraph.detect_planes, sc.x1, sc.x2, sigma=0.5, rng=bad)
    raises(TypeError, message, simulate, 1, rng=bad)


def test_a_seed_and_its_generator_agree():
    for seed in (0, 7, np.int64(7)):
        a = simulate(2, rng=seed)
        b = simulate(2, rng=np.random.default_rng(int(seed)))
        np.testing.assert_array_equal(a.x1, b.x1)
        np.testing.assert_array_equal(a.x2, b.x2)
    assert not np.array_equal(simulate(2, rng=0).x1, simulate(2, rng=7).x1)


def test_a_generator_is_used_not_copied():
    # the caller's generator is advanced: two draws from one generator differ
    gen = np.random.default_rng(3)
    a, b = simulate(1, rng=gen), simulate(1, rng=gen)
    assert not np.array_equal(a.x1, b.x1)
    np.testing.assert_array_equal(a.x1, simulate(1, rng=3).x1)


def test_negative_seed_and_bool_seed_name_the_argument():
    with pytest.raises(ValueError) as info:
        simulate(1, rng=-1)
    assert str(info.value).startswith("rng: ")
    with pytest.raises(TypeError, match="^rng: "):
        simulate(1, rng=True)


# -- numpy scalars are numbers; messages show plain values --------------------------------------

def test_check_sigma_accepts_numpy_scalars():
    for s in (np.float32(2.0), np.float64(2.0), np.int64(2), np.int8(2)):
        out = chk.check_sigma(s)
        assert out == 2.0 and type(out) is float


@pytest.mark.parametrize("value,shown", [(np.float32(-1.0), "-1.0"), (np.float64(0.0), "0.0"), (np.int64(0), "0"),
                                         (np.float32("nan"), "nan"), (-1.5, "-1.5")])
def test_check_sigma_messages_show_plain_values(value, shown):
    with pytest.raises(ValueError, match=rf"sigma: expected a positive finite number of pixels, got {shown}$"):
        chk.check_sigma(value)


def test_check_sigma_string_and_type_errors():
    assert chk.check_sigma("estimate", allow_estimate=True) == "estimate"
    with pytest.raises(ValueError, match=r"sigma: expected a positive number of pixels or 'estimate', got 'half'"):
        chk.check_sigma("half", allow_estimate=True)
    with pytest.raises(TypeError, match="link_sigma: expected a positive number of pixels, got bool"):
        chk.check_sigma(True, "link_sigma")


def test_check_int_accepts_numpy_integers_and_shows_plain_values():
    for v in (np.int64(5), np.int32(5), np.uint8(5), 5):
        out = chk.check_int(v, "n", 1)
        assert out == 5 and type(out) is int
    with pytest.raises(ValueError, match=r"^n: expected an int >= 1, got 0$"):
        chk.check_int(np.int64(0), "n", 1)
    with pytest.raises(TypeError, match=r"^n: expected an int, got float32 2.0$"):
        chk.check_int(np.float32(2.0), "n", 1)
    with pytest.raises(TypeError, match=r"^n: expected an int, got bool True$"):
        chk.check_int(np.bool_(True), "n", 1)


def test_check_choice_shows_plain_values():
    assert chk.check_choice(np.str_("joint"), "method", ("joint", "linear")) == "joint"
    with pytest.raises(ValueError, match=r"^method: expected one of 'joint', 'linear', got 3$"):
        chk.check_choice(np.int64(3), "method", ("joint", "linear"))


def test_plain():
    assert chk.plain(np.float32(2.0)) == 2.0 and type(chk.plain(np.float32(2.0))) is float
    assert type(chk.plain(np.int64(5))) is int
    assert chk.plain("x") == "x"
