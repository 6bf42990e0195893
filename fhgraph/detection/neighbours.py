"""Exact k nearest neighbours of the rows of a small point set (the matches in (x1, x2) space).

OpenCV's FLANN single kd-tree (``cv2.flann_Index``, ``FLANN_INDEX_KDTREE_SINGLE``, unlimited checks:
an exact search) proposes the candidates in float32; their distances are then computed in float64
and sorted, ties broken by index. (scipy's cKDTree did this before; importing scipy.spatial took
0.39 s, half of the first ``fhgraph.estimate(x1, x2, None)`` of a process, and the kd-tree of
OpenCV, a dependency anyway, is as fast.)
"""

from __future__ import annotations

import numpy as np

__all__ = ["nearest_neighbours"]

#: FLANN's FLANN_INDEX_KDTREE_SINGLE (OpenCV's flann/defines.h) and FLANN_CHECKS_UNLIMITED
_KDTREE_SINGLE, _CHECKS_UNLIMITED = 4, -1
#: candidates asked beyond k + 1 (the point itself): float32 near-ties at the k-th neighbour, and
#: copies of a point (which may come before the point itself), are then ranked in float64
_MARGIN = 4


def nearest_neighbours(Z: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(distances (n, k) float64, indices (n, k) int64) of the k nearest other rows of Z (n, d),
    nearest first, ties by index; k is capped at n - 1 (no columns when n < 2 or k < 1). A row's own
    index is never among its neighbours (an exact copy of it is, at distance 0)."""
    import cv2

    Z = np.ascontiguousarray(Z, dtype=np.float64)
    n = len(Z)
    k = min(int(k), n - 1)
    if k < 1:
        return np.zeros((n, 0)), np.zeros((n, 0), np.int64)
    m = min(n, k + 1 + _MARGIN)
    # float32 about the centre of the box (distances do not change): coordinates far from the origin
    # keep their float32 resolution
    Zf = (Z - 0.5 * (Z.min(axis=0) + Z.max(axis=0))).astype(np.float32)
    index = cv2.flann_Index(Zf, {"algorithm": _KDTREE_SINGLE, "leaf_max_size": 10})
    nb, _ = index.knnSearch(Zf, m, params={"checks": _CHECKS_UNLIMITED})
    nb = nb.astype(np.int64)
    d2 = np.zeros(nb.shape)
    for c in range(Z.shape[1]):  # float64 distances, column by column (no (n, m, d) temporary)
        diff = Z[nb, c] - Z[:, c:c + 1]
        d2 += diff * diff
    d2[nb == np.arange(n)[:, None]] = np.inf  # the point itself goes last
    order = np.lexsort((nb, d2), axis=-1)[:, :k]  # by distance, then by index
    rows = np.arange(n)[:, None]
    return np.sqrt(d2[rows, order]), nb[rows, order]
