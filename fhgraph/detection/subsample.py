"""Spatially stratified subsamples of matches: what OpenCV and the plane search see at large N."""

from __future__ import annotations

import numpy as np

__all__ = ["stratified_subsample"]


def stratified_subsample(x: np.ndarray, m: int, gen: np.random.Generator, cells: int = 32) -> np.ndarray:
    """Sorted indices of m of the n points x (n, 2) (all of them when n <= m), spread over the image.

    The bounding box of x is cut into ``cells`` x ``cells`` cells; the points are ranked at random
    within their cell and taken by rank (every occupied cell gives its first point, then its second,
    ...; ties between cells at random), so that dense regions do not crowd out sparse ones and every
    plane keeps points in proportion to the area it covers rather than to its density.
    """
    n = len(x)
    if n <= m:
        return np.arange(n)
    lo, hi = x.min(axis=0), x.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    c = np.minimum((cells * (x - lo) / span).astype(np.int64), cells - 1)
    cell = c[:, 0] * cells + c[:, 1]
    key = gen.random(n)
    order = np.lexsort((key, cell))  # by cell, then at random within it
    first = np.r_[0, np.flatnonzero(np.diff(cell[order])) + 1]
    rank = np.empty(n, dtype=np.int64)
    rank[order] = np.arange(n) - np.repeat(first, np.diff(np.r_[first, n]))
    pick = np.lexsort((gen.random(n), rank))[:m]
    return np.sort(pick)
