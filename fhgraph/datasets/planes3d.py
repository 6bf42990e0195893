"""Plane labels of 3D points by sequential RANSAC (ground-truth plane groups for the real data).

The paper's real experiment groups the Corridor features by the scene plane they lie on ("RANSAC found
three planes of 109, 70 and 42 features"). :func:`plane_labels_from_points3d` reproduces that grouping
from the reconstructed 3D points: repeatedly fit a plane to three random points, keep the plane with
the most inliers (point-plane distance below ``threshold``), refit it by least squares (total least
squares through the centroid, via the SVD) on those inliers, recount, remove the inliers and start
again, until a plane has fewer than ``min_points`` inliers.

Planes are 4-vectors pi = (n, d) with a unit normal n, so that pi^T [X; 1] = n . X + d is the signed
distance of X to the plane in world units.
"""

from __future__ import annotations

import numbers

import numpy as np

from .._checks import check_int as _check_int
from .._checks import as_rng
from ..errors import DegenerateError

__all__ = ["plane_fit", "plane_labels_from_points3d"]

#: cap on the number of entries of one (hypotheses x points) distance block, to bound memory
_BLOCK_ENTRIES = 4_000_000


def _check_points(X, name: str = "X") -> np.ndarray:
    try:
        X = np.asarray(X, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: expected a (N, 3) array of numbers, got {type(X).__name__}") from exc
    if X.ndim != 2 or X.shape[1] != 3:
        raise ValueError(f"{name}: expected shape (N, 3), got {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ValueError(f"{name}: contains non-finite values (NaN or inf)")
    return X


def _fit(X: np.ndarray) -> np.ndarray | None:
    """Least-squares plane (4,) of (N, 3) points, or None if they do not fix a plane (N < 3, collinear)."""
    if len(X) < 3:
        return None
    c = X.mean(axis=0)
    _, s, Vt = np.linalg.svd(X - c, full_matrices=False)
    if s[0] == 0.0 or s[1] <= 1e-12 * s[0]:
        return None
    n = Vt[2]
    if n[np.argmax(np.abs(n))] < 0:
        n = -n
    return np.concatenate([n, [-n @ c]])


def plane_fit(X) -> np.ndarray:
    """Least-squares plane through 3D points (orthogonal regression).

    Minimizes the sum of squared point-plane distances: the plane passes through the centroid c of
    the points and its normal is the right singular vector of the centred points with the smallest
    singular value.

    Args:
        X: (N, 3) points in world units, N >= 3, not all on one line.

    Returns:
        pi: (4,) plane (n, d) with |n| = 1 and pi^T [X; 1] = n . X + d = 0 on the plane, so that
        pi^T [X; 1] is the signed distance in world units. Sign: the entry of n of largest
        magnitude is positive.

    Raises:
        ValueError: X is not (N, 3) finite or N < 3.
        DegenerateError: (a ValueError) the points are (nearly) collinear: the plane is not unique.
    """
    X = _check_points(X)
    if len(X) < 3:
        raise ValueError(f"X: a plane needs at least 3 points, got {len(X)}")
    pi = _fit(X)
    if pi is None:
        raise DegenerateError("X: the points are (nearly) collinear or coincident; the plane is not unique")
    return pi


def _distinct_triples(rng: np.random.Generator, n: int, k: int) -> np.ndarray:
    """(k, 3) index triples drawn uniformly among the triples of distinct indices in [0, n)."""
    a = rng.integers(0, n, size=k)
    b = rng.integers(0, n - 1, size=k)
    b = b + (b >= a)
    c = rng.integers(0, n - 2, size=k)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    c = c + (c >= lo)
    c = c + (c >= hi)
    return np.column_stack([a, b, c])


def _best_minimal_plane(P: np.ndarray, triples: np.ndarray, threshold: float) -> tuple[np.ndarray | None, int]:
    """Plane through the triple of points with the most inliers among P, and that count.

    Degenerate (collinear) triples are skipped. Ties go to the first triple drawn.
    """
    p0, p1, p2 = P[triples[:, 0]], P[triples[:, 1]], P[triples[:, 2]]
    normals = np.cross(p1 - p0, p2 - p0)
    norms = np.linalg.norm(normals, axis=1)
    scale = np.maximum(np.linalg.norm(p1 - p0, axis=1) * np.linalg.norm(p2 - p0, axis=1), np.finfo(float).tiny)
    ok = norms > 1e-9 * scale
    if not np.any(ok):
        return None, 0
    normals = normals[ok] / norms[ok, None]
    d = -np.einsum("ij,ij->i", normals, p0[ok])
    block = max(1, _BLOCK_ENTRIES // len(P))
    counts = np.empty(len(normals), dtype=np.int64)
    for s in range(0, len(normals), block):
        dist = np.abs(normals[s : s + block] @ P.T + d[s : s + block, None])
        counts[s : s + block] = np.count_nonzero(dist < threshold, axis=1)
    best = int(np.argmax(counts))
    return np.concatenate([normals[best], [d[best]]]), int(counts[best])


def plane_labels_from_points3d(
    X,
    *,
    threshold: float,
    min_points: int = 20,
    max_planes: int | None = None,
    rng: np.random.Generator | int | None = None,
    iterations: int = 2000,
) -> np.ndarray:
    """Label 3D points by the plane they lie on, by sequential RANSAC.

    Each round, among the points not yet labelled: draw ``iterations`` triples of distinct points
    (uniformly), take the plane through the triple with the most inliers (|n . X + d| < threshold),
    refit it to those inliers with :func:`plane_fit`, recount the inliers of the refit plane (among
    the unlabelled points), and, if there are at least ``min_points`` of them, give them the next
    label and remove them. Stop when a round finds fewer than ``min_points`` inliers, when fewer than
    ``max(3, min_points)`` points are left or after ``max_planes`` planes. Finally the labels are
    renumbered 0, 1, ... by decreasing plane size (ties in the order found).

    Args:
        X: (T, 3) 3D points in world units (e.g. ``Sequence.points3d``).
        threshold: inlier bound on the point-plane distance, world units, > 0. Required: it depends
            on the scale of the reconstruction (about 0.1 for the bundled Corridor, whose points span
            roughly 30 x 23 x 80 units; see ``fhgraph.datasets``).
        min_points: smallest number of inliers that makes a plane, >= 3.
        max_planes: largest number of planes to extract, >= 1, or None for no limit.
        rng: numpy.random.Generator, int seed, or None. Same seed, same labels.
        iterations: minimal samples (triples) drawn per plane, >= 1.

    Returns:
        labels: (T,) int array, -1 for points on no plane, else 0, 1, ... with plane 0 the largest.
    """
    X = _check_points(X)
    if isinstance(threshold, bool) or not isinstance(threshold, numbers.Real):
        raise TypeError(f"threshold: expected a positive number, got {type(threshold).__name__}")
    threshold = float(threshold)
    if not (np.isfinite(threshold) and threshold > 0):
        raise ValueError(f"threshold: expected a finite number > 0, got {threshold}")
    min_points = _check_int(min_points, "min_points", 3)
    if max_planes is not None:
        max_planes = _check_int(max_planes, "max_planes", 1)
    iterations = _check_int(iterations, "iterations", 1)
    gen = as_rng(rng)

    T = len(X)
    found = np.full(T, -1, dtype=np.int64)
    sizes: list[int] = []
    remaining = np.arange(T)
    while len(remaining) >= min_points and (max_planes is None or len(sizes) < max_planes):
        P = X[remaining]
        plane, count = _best_minimal_plane(P, _distinct_triples(gen, len(P), iterations), threshold)
        if plane is None or count < min_points:
            break
        inliers = np.abs(P @ plane[:3] + plane[3]) < threshold
        refit = _fit(P[inliers])
        if refit is not None:
            inliers = np.abs(P @ refit[:3] + refit[3]) < threshold
        if np.count_nonzero(inliers) < min_points:
            break
        found[remaining[inliers]] = len(sizes)
        sizes.append(int(np.count_nonzero(inliers)))
        remaining = remaining[~inliers]

    # renumber by decreasing size (stable: ties keep the order in which they were found)
    order = np.argsort(-np.asarray(sizes, dtype=np.int64), kind="stable")
    rank = np.empty(len(sizes), dtype=np.int64)
    rank[order] = np.arange(len(sizes))
    labels = np.full(T, -1, dtype=np.int64)
    on_plane = found >= 0
    labels[on_plane] = rank[found[on_plane]]
    return labels
