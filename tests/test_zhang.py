"""Tests of fhgraph/_zhang.py: Zhang's distance between fundamental matrices."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fhgraph import DegenerateError
from fhgraph._zhang import zhang_distance
from fhgraph.geometry import fundamental_from_cameras

SIZE = (640, 480)
K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])


def rotation(axis, angle_deg: float) -> np.ndarray:
    """Rodrigues rotation about a (not necessarily unit) axis."""
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k)
    a = math.radians(angle_deg)
    Kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(a) * Kx + (1.0 - math.cos(a)) * Kx @ Kx


def camera(R: np.ndarray, t) -> np.ndarray:
    return K @ np.column_stack([R, np.asarray(t, dtype=float)])


P1 = camera(np.eye(3), [0.0, 0.0, 0.0])
R2 = rotation([0.1, 1.0, 0.05], 8.0)
T2 = np.array([-1.0, 0.1, 0.2])
F_TRUE = fundamental_from_cameras(P1, camera(R2, T2))


def perturbed(angle_deg: float) -> np.ndarray:
    """F of the pair with camera 2 rotated by a further ``angle_deg`` about a fixed axis."""
    return fundamental_from_cameras(P1, camera(rotation([1.0, -0.3, 0.4], angle_deg) @ R2, T2))


def horizontal_F(shift: float) -> np.ndarray:
    """x2^T F x1 = y1 + shift - y2: the epipolar line of (x1, y1) is the row y = y1 + shift."""
    return np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, shift]])


# ------------------------------------------------------------------------ independent loop version


def _segment_loop(line, W, H):
    """Visible segment of a line (a, b, c) in [0, W] x [0, H] by intersecting it with the 4 borders."""
    a, b, c = line
    pts = []
    if b != 0:
        for x in (0.0, W):
            y = -(a * x + c) / b
            if 0.0 <= y <= H:
                pts.append((x, y))
    if a != 0:
        for y in (0.0, H):
            x = -(b * y + c) / a
            if 0.0 <= x <= W:
                pts.append((x, y))
    if len(pts) < 2:
        return None
    direction = (b, -a)
    pts.sort(key=lambda p: p[0] * direction[0] + p[1] * direction[1])
    start, end = pts[0], pts[-1]
    if math.hypot(end[0] - start[0], end[1] - start[1]) == 0.0:
        return None
    return start, end


def _distance_loop(line, p):
    a, b, c = line
    return abs(a * p[0] + b * p[1] + c) / math.hypot(a, b)


def _zhang_loop(F1, F2, size, samples, seed):
    """Straightforward per-sample implementation drawing random numbers as documented."""
    W, H = float(size[0]), float(size[1])
    gen = np.random.default_rng(seed)
    F1 = np.asarray(F1, dtype=float) / np.linalg.norm(F1)
    F2 = np.asarray(F2, dtype=float) / np.linalg.norm(F2)
    total, count = 0.0, 0
    for Fg, Fe in ((F1, F2), (F2, F1)):
        kept = 0
        while kept < samples:
            ms = gen.random((samples, 2)) * np.array([W, H])
            ts = gen.random(samples)
            for m, t in zip(ms, ts):
                if kept == samples:
                    break
                mh = np.array([m[0], m[1], 1.0])
                seg = _segment_loop(Fg @ mh, W, H)
                if seg is None:
                    continue
                (sx, sy), (ex, ey) = seg
                mp = (sx + t * (ex - sx), sy + t * (ey - sy))
                mph = np.array([mp[0], mp[1], 1.0])
                total += _distance_loop(Fe @ mh, mp) + _distance_loop(Fe.T @ mph, m)
                count += 2
                kept += 1
    return total / count


# ----------------------------------------------------------------------------------------- tests


@pytest.mark.parametrize("scale", [1.0, -3.0, 1e-6])
def test_distance_to_itself_up_to_scale_is_zero(scale):
    assert zhang_distance(F_TRUE, scale * F_TRUE, SIZE, samples=20_000, rng=0) < 1e-9


@pytest.mark.parametrize("shift", [0.5, 2.5, 40.0])
def test_horizontal_epipolar_lines_shifted_by_s_are_at_distance_s(shift):
    # every correspondence exact for one matrix is off by exactly |shift| (in y) for the other
    d = zhang_distance(horizontal_F(0.0), horizontal_F(shift), SIZE, samples=5_000, rng=1)
    assert d == pytest.approx(shift, rel=1e-9)


def test_symmetric_in_F1_F2_up_to_monte_carlo_noise():
    F2 = perturbed(0.3)
    d12 = zhang_distance(F_TRUE, F2, SIZE, samples=40_000, rng=2)
    d21 = zhang_distance(F2, F_TRUE, SIZE, samples=40_000, rng=3)
    assert d12 > 0.5  # a real difference, so the relative check below means something
    assert d21 == pytest.approx(d12, rel=0.03)


def test_agrees_with_independent_loop_implementation():
    F2 = perturbed(0.2)
    vectorized = zhang_distance(F_TRUE, F2, SIZE, samples=2_000, rng=7)
    loop = _zhang_loop(F_TRUE, F2, SIZE, samples=2_000, seed=7)
    assert vectorized == pytest.approx(loop, rel=1e-9)


def test_agrees_with_loop_when_many_lines_miss_the_image():
    # lines y = y1 + 300: about 3/8 of the draws of the F2 pass are rejected (several batches)
    F1, F2 = horizontal_F(0.0), horizontal_F(300.0) + 1e-3 * np.arange(9.0).reshape(3, 3)
    vectorized = zhang_distance(F1, F2, SIZE, samples=800, rng=11)
    loop = _zhang_loop(F1, F2, SIZE, samples=800, seed=11)
    assert vectorized == pytest.approx(loop, rel=1e-9)


def test_grows_linearly_with_a_small_perturbation():
    d1 = zhang_distance(F_TRUE, perturbed(0.05), SIZE, samples=30_000, rng=4)
    d2 = zhang_distance(F_TRUE, perturbed(0.10), SIZE, samples=30_000, rng=4)
    assert 0.0 < d1 < d2
    assert d2 / d1 == pytest.approx(2.0, rel=0.1)


def test_seeded_rng_reproduces_exactly():
    F2 = perturbed(0.3)
    a = zhang_distance(F_TRUE, F2, SIZE, samples=5_000, rng=5)
    b = zhang_distance(F_TRUE, F2, SIZE, samples=5_000, rng=5)
    c = zhang_distance(F_TRUE, F2, SIZE, samples=5_000, rng=np.random.default_rng(5))
    other = zhang_distance(F_TRUE, F2, SIZE, samples=5_000, rng=6)
    assert a == b == c
    assert other != a


def test_invisible_epipolar_lines_raise():
    # every epipolar line of F1 is the row y = y1 + 10000, far below the image
    with pytest.raises(DegenerateError, match="epipolar lines of F1 cross.*nearly no epipolar line is visible"):
        zhang_distance(horizontal_F(10_000.0), horizontal_F(0.0), SIZE, samples=50, rng=0)
    with pytest.raises(DegenerateError, match="epipolar lines of F2 cross"):
        zhang_distance(horizontal_F(0.0), horizontal_F(10_000.0), SIZE, samples=50, rng=0)


@pytest.mark.parametrize(
    ("F1", "F2", "message"),
    [
        (np.eye(3, 4), F_TRUE, r"F1: expected shape \(3, 3\), got \(3, 4\)"),
        (F_TRUE, np.full((3, 3), np.nan), r"F2: expected a finite non-zero \(3, 3\) matrix"),
        (np.zeros((3, 3)), F_TRUE, r"F1: expected a finite non-zero \(3, 3\) matrix"),
    ],
)
def test_bad_matrices_raise_naming_the_argument(F1, F2, message):
    with pytest.raises(ValueError, match=message):
        zhang_distance(F1, F2, SIZE)


@pytest.mark.parametrize("size", [(640,), (0, 480), (640, -1), (640, np.inf), "ab", (1, 2, 3)])
def test_bad_image_size_raises(size):
    with pytest.raises(ValueError, match="image_size: expected two positive numbers"):
        zhang_distance(F_TRUE, F_TRUE, size)


def test_non_numeric_matrix_raises_type_error():
    with pytest.raises(TypeError, match="F2: expected a \\(3, 3\\) numeric matrix"):
        zhang_distance(F_TRUE, "F", SIZE)


def test_bad_samples_and_rng_raise():
    with pytest.raises(ValueError, match="samples: expected an int >= 1, got 0"):
        zhang_distance(F_TRUE, F_TRUE, SIZE, samples=0)
    with pytest.raises(TypeError, match="samples: expected an int"):
        zhang_distance(F_TRUE, F_TRUE, SIZE, samples=10.5)
    with pytest.raises(TypeError, match="rng: expected a numpy.random.Generator, an int seed or None, got str"):
        zhang_distance(F_TRUE, F_TRUE, SIZE, rng="seed")
