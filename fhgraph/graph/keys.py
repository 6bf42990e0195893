"""GTSAM keys of a view pair's variables: built here and nowhere else."""

from __future__ import annotations

import gtsam

__all__ = ["Keys"]


class Keys:
    """GTSAM keys of one view pair's variables (pair index ``pair`` for linked graphs).

    ``e``: the epipole e2 (Unit3); ``R``: the 2x3 matrix of eq. (7) (6-vector); ``A``: the 3x3
    matrix of eqs. (3, 4) (9-vector); ``v(k)``: v_k or vbar_k of the plane at position k (3-vector);
    ``h(k)``: a free homography vec(H_k) (9-vector).
    """

    def __init__(self, pair: int = 0):
        self.pair = int(pair)
        self.e = gtsam.symbol("e", self.pair)
        self.R = gtsam.symbol("r", self.pair)
        self.A = gtsam.symbol("a", self.pair)

    def v(self, k: int) -> int:
        """Key of v_k (reduced) or vbar_k (full) for the plane at position k."""
        return gtsam.symbol("v", self.pair * 100_000 + int(k))

    def h(self, k: int) -> int:
        """Key of the free homography of the plane at position k (separate estimates)."""
        return gtsam.symbol("h", self.pair * 100_000 + int(k))
