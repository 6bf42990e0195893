"""Spatially stratified subsamples of matches: what OpenCV and the plane search see at large N."""

from __future__ import annotations

import numpy as np

__all__ = ["distinct_matches", "stratified_subsample"]


def stratified_subsample(x: np.ndarray, m: int, gen: np.random.Generator, cells: int = 32) -> np.ndarray:
    """Sorted indices of m of the n points x (n, 2) (all of them when n <= m), spread over the image
    in proportion to the points (stratified sampling with proportional allocation).

    The bounding box of x is cut into ``cells`` x ``cells`` cells; each cell gives about m n_c / n of
    its n_c points (systematic sampling: the point of random rank r in a cell has the key
    (r + U_c) / n_c, U_c uniform per cell, and the m smallest keys are taken). So the subsample keeps
    the matches' mix: a region holding 10% of the matches gives 10% of the subsample, as a uniform
    draw would, but no region is left out or crowded in by chance. (Allocating by area instead,
    the same number per occupied cell, lets matches spread thinly over the whole image - wrong
    matches, points on no plane - crowd out the dense planes: 25% of 50,000 simulated matches on no
    plane became 75% of the subsample, and the plane search then split and invented planes.)
    """
    n = len(x)
    if n <= m:
        return np.arange(n)
    lo, hi = x.min(axis=0), x.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    c = np.minimum((cells * (x - lo) / span).astype(np.int64), cells - 1)
    cell = c[:, 0] * cells + c[:, 1]
    order = np.lexsort((gen.random(n), cell))  # by cell, then at random within it
    first = np.r_[0, np.flatnonzero(np.diff(cell[order])) + 1]
    count = np.diff(np.r_[first, n])
    rank = np.arange(n) - np.repeat(first, count)  # in cell order
    key = (rank + np.repeat(gen.random(len(first)), count)) / np.repeat(count, count)
    return np.sort(order[np.argpartition(key, m - 1)[:m]])


def distinct_matches(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Sorted indices of the first copy of every distinct match of (n, 2) x1, x2 (both points equal
    make a copy): all of them when no match repeats."""
    _, first = np.unique(np.column_stack([x1, x2]), axis=0, return_index=True)
    return np.arange(len(x1)) if len(first) == len(x1) else np.sort(first)
