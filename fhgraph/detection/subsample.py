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
    lo = np.array([x[:, 0].min(), x[:, 1].min()])  # column by column: 30x faster than over axis 0
    hi = np.array([x[:, 0].max(), x[:, 1].max()])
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
    make a copy): all of them when no match repeats.

    Copies share a key (a fixed combination of the four coordinates), so one sort of n keys finds the
    candidates and only those are compared row by row (``np.unique`` over the rows of all matches took
    0.3 ms at 400 matches and 140 ms at 100,000, against 0.04 and 6 ms)."""
    n = len(x1)
    key = x1[:, 0] + 1.6180339887498949 * x1[:, 1] + 2.718281828459045 * x2[:, 0] + 3.141592653589793 * x2[:, 1]
    ks = np.sort(key)
    if not np.any(ks[1:] == ks[:-1]):  # (a sort alone: twice as fast as an argsort)
        return np.arange(n)
    order = np.argsort(key)
    same = key[order[1:]] == key[order[:-1]]
    grouped = np.zeros(n, bool)
    grouped[1:] |= same
    grouped[:-1] |= same
    cand = np.sort(order[grouped])  # matches that share a key with another, in input order
    _, first = np.unique(np.column_stack([x1[cand], x2[cand]]), axis=0, return_index=True)
    keep = np.ones(n, bool)
    keep[cand] = False
    keep[cand[first]] = True  # the first copy of each (np.unique's first occurrence in input order)
    return np.flatnonzero(keep)
