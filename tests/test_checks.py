"""fhgraph._checks: numpy scalars are numbers; messages show plain values."""

import numpy as np
import pytest

from fhgraph import _checks as chk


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
