"""Is there parallax off a homography? The a-contrario test of an epipolar geometry F = [e2]x H.

When one homography H holds most matches (a planar scene, a pure rotation), the matches off it are
real points off the plane, with parallax, or wrong matches. An F fitted to the matches cannot tell:
every F = [e2]x H explains the matches of H, and its two free parameters (e2) fit any 2 matches off
H exactly, and more by chance. A match (x1, x2) off the plane constrains e2 to its parallax line
x2 x (H x1) (plane + parallax, H&Z Sec. 13.3); real parallax puts every such line through one point,
wrong matches put them anywhere.

:func:`parallax_log10_nfa` samples e2 as the meet of two parallax lines (RANSAC over pairs), keeps the
one with the most matches within the epipolar bound t_F of F = [e2]x H, and scores it as the plane
search scores a plane (:meth:`fhgraph.detection.ransac.PlaneSearch.log10_nfa`; Moisan and Stival
2004): the chance probability p of falling within sqrt(t_F) is measured from the matches at Sampson
distances in [sqrt(t_F), 5 sqrt(t_F)) (one-dimensional errors: across the epipolar lines), and
NFA = C(n, 2) P[Binomial(n - 2, p) >= k - 2] for k of the n matches off H within the bound: the
expected number of pairs that would gather that much support by chance. Parallax is there when
NFA is below the detection's ``max_nfa`` (1).
"""

from __future__ import annotations

import math

import numpy as np

from .ransac import CHANCE_BAND, log10_binomial_tail
from .subsample import stratified_subsample

__all__ = ["parallax_log10_nfa"]

_CHUNK = 64
#: the epipole hypotheses are ranked on at most this many matches: at 130,000 matches (planes=False, a
#: third of them wrong) ranking 500 hypotheses on all the matches off the homography took about 2 s of
#: the estimate's 3.9 (2.2 s with this bound, the same F and inliers)
SCORE_MATCHES = 5000


def _coefficients(H: np.ndarray, HX1: np.ndarray, X2: np.ndarray) -> np.ndarray:
    """(5, n, 3): for an epipole e, the Sampson error (14) of match i under F = [e]x H is
    (e . c0_i)^2 / sum_{j=1..4} (e . cj_i)^2, every term linear in e: c0 gives x2^T F x1 =
    e . (H x1 x x2) (a triple product), c1 and c2 the first two coordinates of F x1 = e x H x1, c3 and
    c4 those of F^T x2 = -H^T (e x x2). HX1 (n, 3) = the rows H x1, X2 (n, 3) homogeneous, last
    coordinate 1. (K hypotheses then cost five (K, 3) x (3, n) products instead of (K, n, 3) cross
    products.)"""
    h1, h2, h3 = HX1[:, 0], HX1[:, 1], HX1[:, 2]
    u, v = X2[:, 0], X2[:, 1]
    z = np.zeros_like(u)
    c = np.empty((5, len(u), 3))
    c[0] = np.cross(HX1, X2)
    c[1] = np.column_stack([z, h3, -h2])  # (e x HX1)_x = e_y h3 - e_z h2
    c[2] = np.column_stack([-h3, z, h1])  # (e x HX1)_y = e_z h1 - e_x h3
    # e x x2 = (e_y - e_z v, e_z u - e_x, e_x v - e_y u); column j of -(e x x2)^T H:
    for j in (0, 1):
        c[3 + j] = -np.column_stack([-H[1, j] + v * H[2, j], H[0, j] - u * H[2, j], -v * H[0, j] + u * H[1, j]])
    return c


def _sampson(E: np.ndarray, C: np.ndarray) -> np.ndarray:
    """(K, n) Sampson errors (14) of the matches under F_k = [e_k]x H for the (K, 3) epipoles E, from
    the :func:`_coefficients` C of H and the matches: F x1 = e x (H x1) and F^T x2 = -H^T (e x x2)."""
    num, a, b, c, d = (E @ C[i].T for i in range(5))
    return num * num / np.maximum(a * a + b * b + c * c + d * d, 1e-300)


def parallax_log10_nfa(H: np.ndarray, x1: np.ndarray, x2: np.ndarray, t_F: float, rng, hypotheses: int = 500,
                       epipoles=None) -> tuple[float, np.ndarray]:
    """(log10 NFA of the best F = [e2]x H, (n,) bool: its matches within t_F) for the (n, 2) pixel
    matches x1, x2 that H does not hold; t_F the epipolar bound (pixels^2, Sampson error (14)); rng
    a numpy Generator; at most ``hypotheses`` pairs of parallax lines, and the (m, 3) homogeneous
    ``epipoles`` (pixels) as further hypotheses (e.g. that of a robust F). log10 NFA is +inf for
    fewer than 3 matches (2 parallax lines always meet)."""
    n = len(x1)
    if n < 3:
        return math.inf, np.zeros(n, bool)
    X1 = np.column_stack([x1, np.ones(n)])
    X2 = np.column_stack([x2, np.ones(n)])
    HX1 = X1 @ H.T
    lines = np.cross(X2, HX1)
    lines /= np.maximum(np.linalg.norm(lines, axis=1), 1e-300)[:, None]
    total = n * (n - 1) // 2
    if total <= hypotheses:
        i, j = np.triu_indices(n, 1)
    else:
        i = rng.integers(0, n, size=hypotheses)
        j = (i + rng.integers(1, n, size=hypotheses)) % n  # j != i
    E = np.cross(lines[i], lines[j])  # (K, 3): the epipole of each pair
    if epipoles is not None:
        E = np.vstack([np.reshape(np.asarray(epipoles, dtype=float), (-1, 3)), E])
    ok = np.linalg.norm(E, axis=1) > 1e-12
    E = E[ok] / np.linalg.norm(E[ok], axis=1)[:, None]
    if len(E) == 0:
        return math.inf, np.zeros(n, bool)
    best_count, best_e = -1, None
    C = _coefficients(H, HX1, X2)
    # the hypotheses are ranked on at most SCORE_MATCHES of the matches (a stratified subsample), the best
    # one is scored on all of them
    Cs = C if n <= SCORE_MATCHES else C[:, stratified_subsample(x1, SCORE_MATCHES, np.random.default_rng(0))]
    for a in range(0, len(E), _CHUNK):  # chunks of hypotheses bound the memory (5 K x n)
        S = _sampson(E[a:a + _CHUNK], Cs)
        counts = (S < t_F).sum(axis=1)
        b = int(np.argmax(counts))
        if counts[b] > best_count:
            best_count, best_e = int(counts[b]), E[a + b]
    S = _sampson(best_e[None], C)[0]
    inl = S < t_F
    k = int(inl.sum())
    band = int(((S >= t_F) & (S < CHANCE_BAND**2 * t_F)).sum())
    p = min((band + 1.0) / ((CHANCE_BAND - 1.0) * max(n - k, 1)), 0.5)
    log_tests = math.log10(total)
    return log_tests + log10_binomial_tail(n - 2, k - 2, p), inl
