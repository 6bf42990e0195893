"""F-distribution quantiles of the relief test against scipy's (scipy is a test dependency only)."""

import math

import pytest
from scipy.special import fdtr, fdtri

from fhgraph.geometry.fdist import f_cdf, f_quantile

DOF = [1, 2, 3, 5, 8, 13, 30, 99, 100, 101, 400, 1000, 3000]
LEVELS = [0.01, 0.5, 0.9, 0.95, 0.99, 0.999, 0.9999]


@pytest.mark.parametrize("n1", DOF)
def test_quantiles_and_cdf_match_scipy(n1):
    for n2 in DOF:
        for level in LEVELS:
            q = f_quantile(level, n1, n2)
            assert q == pytest.approx(float(fdtri(n1, n2, level)), rel=1e-10), (n1, n2, level)
        for x in (0.05, 0.7, 1.0, 2.5, 40.0):
            assert f_cdf(x, n1, n2) == pytest.approx(float(fdtr(n1, n2, x)), rel=0.0, abs=1e-12), (n1, n2, x)
            assert f_cdf(x, n1, n2, upper=True) == pytest.approx(1.0 - float(fdtr(n1, n2, x)), abs=1e-12)


def test_upper_tail_keeps_its_relative_precision():
    """Far in the tail P(X > x) is tiny: computed as such, not as 1 - P(X <= x) (which is 0 there)."""
    level = 1.0 - 1e-12  # as a double, 1 - level = 9.99978e-13
    x = f_quantile(level, 5, 40)
    assert f_cdf(x, 5, 40, upper=True) == pytest.approx(1.0 - level, rel=1e-12, abs=0.0)
    assert 0.0 < f_cdf(2.0 * x, 5, 40, upper=True) < 1e-3 * f_cdf(x, 5, 40, upper=True)  # still resolved


def test_large_degrees_of_freedom_tend_to_the_chi_square_limit():
    """F(n1, n2) -> chi2_n1 / n1 as n2 grows: chi2_1's 90% quantile is 2.705543454095404."""
    assert f_quantile(0.9, 1, 10**7) == pytest.approx(2.705543454095404, rel=1e-6)
    assert math.isfinite(f_quantile(0.99, 10**5, 10**5))


@pytest.mark.parametrize("args", [(0.0, 3, 4), (1.0, 3, 4), (float("nan"), 3, 4), (0.5, 0, 4), (0.5, 3, -1)])
def test_bad_arguments_are_refused(args):
    with pytest.raises(ValueError):
        f_quantile(*args)
