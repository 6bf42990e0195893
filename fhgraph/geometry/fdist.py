"""Quantiles of Fisher's F distribution, for the relief test (:mod:`fhgraph.geometry.relief`).

The F(n1, n2) distribution function is the regularized incomplete beta function,
P(X <= x) = I_w(n1 / 2, n2 / 2) with w = n1 x / (n1 x + n2), evaluated by its continued fraction
(modified Lentz; Press et al., Numerical Recipes, 3rd ed., Sec. 6.4) on the side where it converges
fast (I_w(a, b) = 1 - I_(1-w)(b, a), with 1 - w = n2 / (n1 x + n2) computed directly), and above
the median the upper tail itself. The quantile is found by Newton's method on log x from Paulson's
approximation (5-6 evaluations on average), kept inside a bracket that bisection shrinks when a step
leaves it. This is what scipy.special.fdtri computes: 1e-10 relative against it at 1-3000 degrees of
freedom (tested), 1e-14 against mpmath's incomplete beta where checked (scipy's own log-beta loses
1e-11 at 5e4 degrees of freedom). scipy itself took 0.25 s to import.
"""

from __future__ import annotations

import math
from functools import lru_cache

__all__ = ["f_cdf", "f_quantile"]

_TINY = 1e-300
_EPS = 1e-16


def _beta_cf(a: float, b: float, x: float) -> float:
    """The continued fraction of I_x(a, b) (modified Lentz), for x < (a + 1) / (a + b + 2)."""
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > _TINY else _TINY)
    h = d
    for m in range(1, 100_000):  # O(sqrt(max(a, b))) terms
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > _TINY else _TINY)
        c = 1.0 + aa / c
        c = c if abs(c) > _TINY else _TINY
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > _TINY else _TINY)
        c = 1.0 + aa / c
        c = c if abs(c) > _TINY else _TINY
        step = d * c
        h *= step
        if abs(step - 1.0) < _EPS:
            break
    return h


def _stirling(x: float) -> float:
    """lgamma(x) - ((x - 1/2) log x - x + log(2 pi) / 2), x >= _STIRLING_MIN (error below 1e-17)."""
    r = 1.0 / (x * x)
    return (1.0 / 12.0 - r * (1.0 / 360.0 - r * (1.0 / 1260.0 - r / 1680.0))) / x


_STIRLING_MIN = 100.0


def _log_beta(a: float, b: float) -> float:
    """log B(a, b). With the larger argument large, lgamma(b) - lgamma(a + b) by Stirling's series
    (no cancellation of two large log-gammas: those lost 1e-10 relative at b = 5e4)."""
    a, b = min(a, b), max(a, b)
    if b < _STIRLING_MIN:
        return math.lgamma(a) + math.lgamma(b) - math.lgamma(a + b)
    return (math.lgamma(a) - (b - 0.5) * math.log1p(a / b) - a * math.log(a + b) + a
            + _stirling(b) - _stirling(a + b))


def _beta_inc(a: float, b: float, x: float, y: float, log_x: float, log_y: float) -> float:
    """I_x(a, b), the regularized incomplete beta function, given x, y = 1 - x and their logs (all
    computed without cancellation by the caller)."""
    if x <= 0.0:
        return 0.0
    if y <= 0.0:
        return 1.0
    front = math.exp(a * log_x + b * log_y - _log_beta(a, b))
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _beta_cf(a, b, x) / a
    return 1.0 - front * _beta_cf(b, a, y) / b


def f_cdf(x: float, n1: float, n2: float, upper: bool = False) -> float:
    """P(X <= x) for X ~ F(n1, n2), n1, n2 > 0 degrees of freedom; ``upper``: P(X > x), computed
    as such (I_(1-w)(n2 / 2, n1 / 2)), not as 1 - P(X <= x)."""
    if x <= 0.0:
        return 1.0 if upper else 0.0
    r = n1 * x / n2  # w = r / (1 + r), 1 - w = 1 / (1 + r)
    log1p_r = math.log1p(r)
    log_w = -math.log1p(1.0 / r) if r > 1.0 else math.log(r) - log1p_r  # no cancellation either way
    w, v, log_v = r / (1.0 + r), 1.0 / (1.0 + r), -log1p_r
    if upper:
        return _beta_inc(0.5 * n2, 0.5 * n1, v, w, log_v, log_w)
    return _beta_inc(0.5 * n1, 0.5 * n2, w, v, log_w, log_v)


def _log_slope(u: float, n1: float, n2: float) -> float:
    """log of d P(X <= x) / d log x at x = e^u (the density times x), without overflow."""
    a, b = 0.5 * n1, 0.5 * n2
    lr = math.log(n1 / n2) + u  # log r, r = n1 x / n2
    log1p_r = lr + math.log1p(math.exp(-lr)) if lr > 0.0 else math.log1p(math.exp(lr))
    return a * lr - (a + b) * log1p_r - _log_beta(a, b)


def _normal_quantile(p: float) -> float:
    """Phi^-1(p), to about 5e-4 (Abramowitz and Stegun 26.2.23): a start for Newton's method."""
    q = min(p, 1.0 - p)
    t = math.sqrt(-2.0 * math.log(q))
    z = t - (2.515517 + t * (0.802853 + t * 0.010328)) / (1.0 + t * (1.432788 + t * (0.189269 + t * 0.001308)))
    return z if p > 0.5 else -z


def _start(level: float, n1: float, n2: float) -> float:
    """log of Paulson's approximation of the quantile (the Wilson-Hilferty cube root of each chi-square);
    0 where it fails (few degrees of freedom far in the tail)."""
    z = _normal_quantile(level)
    a, b = 2.0 / (9.0 * n1), 2.0 / (9.0 * n2)
    den = (1.0 - b) ** 2 - z * z * b
    disc = (1.0 - a) ** 2 * b + (1.0 - b) ** 2 * a - z * z * a * b
    if den <= 0.0 or disc < 0.0:
        return 0.0
    y = ((1.0 - a) * (1.0 - b) + z * math.sqrt(disc)) / den  # x^(1/3)
    return 3.0 * math.log(y) if y > 0.0 else 0.0


#: the longest Newton step in log x (a factor e^2)
_MAX_STEP = 2.0


@lru_cache(maxsize=4096)
def f_quantile(level: float, n1: float, n2: float) -> float:
    """The ``level`` quantile of F(n1, n2): x with P(X <= x) = level, level in (0, 1), n1, n2 > 0."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"level: expected a probability in (0, 1), got {level!r}")
    if not (n1 > 0 and n2 > 0):
        raise ValueError(f"n1, n2: expected positive degrees of freedom, got {n1!r}, {n2!r}")
    # g(u) = P(X <= e^u) - level, from the upper tail above the median (near 1 the lower tail has
    # only absolute precision, which the quantile of a flat tail magnifies)
    upper = level > 0.5

    def g_of(u):
        return 1.0 - level - f_cdf(math.exp(u), n1, n2, True) if upper else f_cdf(math.exp(u), n1, n2) - level

    u, lo, hi = _start(level, n1, n2), -math.inf, math.inf  # lo, hi: g(lo) < 0 <= g(hi), once known
    for _ in range(400):
        g = g_of(u)
        if g < 0.0:
            lo = u
        else:
            hi = u
        slope = math.exp(_log_slope(u, n1, n2))
        step = -g / slope if slope > 0.0 else math.copysign(_MAX_STEP, -g)
        step = max(-_MAX_STEP, min(_MAX_STEP, step))
        tol = 1e-15 * max(1.0, abs(u))
        if abs(step) <= tol or hi - lo <= tol:
            return math.exp(u + step)
        new = u + step
        if not lo < new < hi:  # outside the bracket: bisect it (or walk on until there is one)
            new = 0.5 * (lo + hi) if math.isfinite(lo) and math.isfinite(hi) else new
        u = new
    return math.exp(u)
