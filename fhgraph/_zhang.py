"""Zhang's distance between two fundamental matrices (Monte-Carlo, in pixels).

Z. Zhang, "Determining the epipolar geometry and its uncertainty: a review", IJCV 27(2), 1998,
section "An example of fundamental matrix comparison". The distance is the mean distance between
points and epipolar lines when correspondences that are *exact* for one matrix are checked with the
other, so it measures the difference between F1 and F2 over the visible part of the images (a value
in pixels, unlike the Frobenius distance of normalized matrices).
"""

from __future__ import annotations

import numbers

import numpy as np

from ._checks import as_rng, check_matrix3
from .errors import DegenerateError

__all__ = ["zhang_distance"]

#: one pass gives up when fewer than `samples` of `_MAX_BATCHES * samples` drawn lines are visible
_MAX_BATCHES = 100


def _check_F(F, name: str) -> np.ndarray:
    """Finite nonzero (3, 3) matrix scaled to unit Frobenius norm (the distance ignores scale)."""
    F = check_matrix3(F, name)
    return F / np.linalg.norm(F)


def _check_image_size(image_size) -> tuple[float, float]:
    try:
        size = np.asarray(image_size, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"image_size: expected two positive numbers (W, H), got {image_size!r}") from exc
    if size.shape != (2,) or not np.all(np.isfinite(size)) or not np.all(size > 0) or np.any(size > 1e9):
        raise ValueError(f"image_size: expected two positive numbers (W, H) up to 1e9 px, got {image_size!r}")
    return float(size[0]), float(size[1])


def _lines(F: np.ndarray, x: np.ndarray, y: np.ndarray, transpose: bool = False):
    """(a, b, c) (each (N,)) of the lines F (x, y, 1) (or F^T (x, y, 1)), one coordinate at a time."""
    M = F.T if transpose else F
    return (M[0, 0] * x + M[0, 1] * y + M[0, 2], M[1, 0] * x + M[1, 1] * y + M[1, 2],
            M[2, 0] * x + M[2, 1] * y + M[2, 2])


def _clip_lines(a, b, c, W: float, H: float):
    """Visible segments of the lines a x + b y + c = 0 ((N,) each) in the rectangle [0, W] x [0, H].

    Returns (px, py, ux, uy, lo, hi, visible): the segment is p + t u for t in [lo, hi], with u the
    unit direction (b, -a) / |(a, b)| and p the foot of the perpendicular from the image centre;
    each pair of borders bounds t (slab clipping). A line is visible when its segment inside the
    rectangle has positive length.
    """
    nrm = np.sqrt(a * a + b * b)
    ok = nrm > 0
    inv = 1.0 / np.where(ok, nrm, 1.0)
    ux, uy = b * inv, -a * inv  # the normal is (a, b) / |(a, b)| = (-uy, ux)
    cx, cy = 0.5 * W, 0.5 * H
    s = -uy * cx + ux * cy + c * inv  # signed distance of the centre to the line
    px, py = cx + s * uy, cy - s * ux
    lo = np.full(len(a), -np.inf)
    hi = np.full(len(a), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for uk, pk, size in ((ux, px, W), (uy, py, H)):
            moving = uk != 0
            t1 = (0.0 - pk) / uk
            t2 = (size - pk) / uk
            lo = np.where(moving, np.maximum(lo, np.minimum(t1, t2)), lo)
            hi = np.where(moving, np.minimum(hi, np.maximum(t1, t2)), hi)
            ok &= moving | ((pk >= 0.0) & (pk <= size))  # parallel to these borders: visible between them
    ok &= hi > lo
    return px, py, ux, uy, lo, hi, ok


def _point_line_distance(a, b, c, x, y, norm) -> np.ndarray:
    """Euclidean distances (N,) of the points (x, y) to the lines (a, b, c), norm = |(a, b)| > 0, pixels."""
    return np.abs(a * x + b * y + c) / norm


def _one_pass(Fg: np.ndarray, Fe: np.ndarray, W: float, H: float, samples: int, gen, label: str) -> np.ndarray:
    """Distances (2 * samples,) for correspondences exact under Fg (generator), checked with Fe.

    Each batch draws its candidates whole (the random numbers of the docstring of
    :func:`zhang_distance`); only the visible ones are carried on (a pass of 20,000 samples over
    frames 0 and 4 of the Corridor took 7.95 ms with every candidate carried in (N, 3) stacks, 4.04
    with these: the minimum of 6 interleaved runs)."""
    size = np.array([W, H])
    kept: list[np.ndarray] = []
    n_kept = 0
    for _ in range(_MAX_BATCHES):
        m = gen.random((samples, 2)) * size  # uniform in [0, W) x [0, H) of image 1
        t = gen.random(samples)  # position on the visible segment in image 2
        mx, my = m[:, 0], m[:, 1]
        px, py, ux, uy, lo, hi, visible = _clip_lines(*_lines(Fg, mx, my), W, H)  # epipolar lines Fg m
        idx = np.flatnonzero(visible)
        if len(idx):
            mx, my, lo = mx[idx], my[idx], lo[idx]
            pos = lo + t[idx] * (hi[idx] - lo)  # m' = start + t (end - start) on the segment
            qx, qy = px[idx] + pos * ux[idx], py[idx] + pos * uy[idx]
            a2, b2, c2 = _lines(Fe, mx, my)  # Fe m, in image 2
            a1, b1, c1 = _lines(Fe, qx, qy, transpose=True)  # Fe^T m', in image 1
            n2, n1 = np.sqrt(a2 * a2 + b2 * b2), np.sqrt(a1 * a1 + b1 * b1)
            # an evaluating line with (a, b) = 0 (a point at an epipole of Fe) has no distance: skip it
            keep = (n2 > 0) & (n1 > 0)
            if not keep.all():
                qx, qy, mx, my, a2, b2, c2, n2, a1, b1, c1, n1 = (
                    v[keep] for v in (qx, qy, mx, my, a2, b2, c2, n2, a1, b1, c1, n1))
            if len(qx):
                d = np.column_stack([_point_line_distance(a2, b2, c2, qx, qy, n2),
                                     _point_line_distance(a1, b1, c1, mx, my, n1)])
                kept.append(d)
                n_kept += len(d)
        if n_kept >= samples:
            return np.concatenate(kept)[:samples].ravel()
    raise DegenerateError(
        f"zhang_distance: only {n_kept} of {_MAX_BATCHES * samples} epipolar lines of {label} cross the "
        f"{W:g} x {H:g} image (fewer than 1 in {_MAX_BATCHES}); nearly no epipolar line is visible, so "
        "the distance is not defined for this image size"
    )


def zhang_distance(
    F1,
    F2,
    image_size,
    *,
    samples: int = 50_000,
    rng: np.random.Generator | int | None = None,
) -> float:
    """Zhang's distance between two fundamental matrices, in pixels (Zhang, IJCV 1998).

    Both images have the size ``image_size`` = (W, H); a point is visible when it lies in
    [0, W) x [0, H) (x = column, y = row). The procedure, for (Fg, Fe) = (F1, F2) and then, with the
    roles of the two matrices reversed as in Zhang's procedure, (Fg, Fe) = (F2, F1):

    1. draw m uniformly in image 1;
    2. draw its epipolar line Fg m in image 2; if the line does not cross image 2, reject m;
    3. draw m' uniformly on the visible segment of that line (so x'^T Fg x = 0 exactly);
    4. record d' = distance of m' to the line Fe m (image 2) and d = distance of m to the line
       Fe^T m' (image 1).

    Each pass keeps the first ``samples`` accepted draws; the result is the mean of all 4 *
    ``samples`` distances. It is 0 when F1 ~ F2 (up to scale and sign) and symmetric in F1 and F2 up
    to Monte-Carlo noise (the two passes swap). The exceptional draws where Fe m or Fe^T m' has no
    direction (m or m' at an epipole of Fe, probability 0) are rejected too.

    Random numbers, for reproducibility: each pass draws batches of ``samples`` candidates, each batch
    as ``m = rng.random((samples, 2)) * (W, H)`` followed by ``t = rng.random(samples)`` with
    m' = start + t (end - start) on the visible segment, which runs in the direction (b, -a) of the
    line (a, b, c) = Fg m, until ``samples`` are accepted (the first ``samples`` accepted, in draw
    order, are kept); the F1 pass comes first. A pass that needs more than 100 batches (fewer than
    1 % of the lines visible) raises.

    Args:
        F1: (3, 3) fundamental matrix, x2^T F1 x1 = 0 (any scale and sign).
        F2: (3, 3) fundamental matrix in the same convention.
        image_size: (W, H) of both images, pixels, two positive numbers.
        samples: accepted samples per pass, int >= 1.
        rng: numpy.random.Generator, int seed, or None. The same seed gives the same value.

    Returns:
        The mean point-to-epipolar-line distance in pixels, a float >= 0.

    Raises:
        ValueError: a matrix is not 3x3, finite and nonzero; image_size is not two positive numbers;
            or samples < 1.
        DegenerateError: (a ValueError) nearly no epipolar line of F1 (or F2) crosses the image.
        TypeError: a matrix is not numeric, samples is not an int, or rng is of the wrong type.
    """
    F1 = _check_F(F1, "F1")
    F2 = _check_F(F2, "F2")
    W, H = _check_image_size(image_size)
    if isinstance(samples, bool) or not isinstance(samples, numbers.Integral):
        raise TypeError(f"samples: expected an int, got {type(samples).__name__}")
    if samples < 1:
        raise ValueError(f"samples: expected an int >= 1, got {samples}")
    samples = int(samples)
    gen = as_rng(rng)
    d12 = _one_pass(F1, F2, W, H, samples, gen, "F1")
    d21 = _one_pass(F2, F1, W, H, samples, gen, "F2")
    return float(np.mean(np.concatenate([d12, d21])))
