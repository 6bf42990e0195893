"""The pixel <-> normalized frame conversion of points, F, H_k and e2 (one place for it).

A frame is a pair of similarities T1, T2 (3, 3) with x_n = T x (homogeneous), for example the
common-scale transforms of :func:`fhgraph.geometry.common_scale_transforms`. Then
F_n = T2^-T F T1^-1 and H_n = T2 H T1^-1, and back F = T2^T F_n T1, H = T2^-1 H_n T1 (H&Z Sec. 4.4.4).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .normalization import common_scale_transforms, normalize_matrix, normalize_vector

__all__ = ["Frame", "apply_similarity"]


def apply_similarity(T: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(N, 2) points T x for an affine T (3, 3) (last row 0, 0, 1) and (N, 2) points x."""
    return x @ T[:2, :2].T + T[:2, 2]


@dataclass(frozen=True)
class Frame:
    """A normalized frame of a view pair: T1, T2 (3, 3) pixel -> normalized, and the common scale s
    (Sampson errors in the frame are s^2 times those in pixels)."""

    T1: np.ndarray
    T2: np.ndarray
    s: float

    @classmethod
    def common_scale(cls, x1: np.ndarray, x2: np.ndarray) -> Frame:
        """The frame of :func:`common_scale_transforms` of (N, 2) pixel points x1, x2."""
        return cls(*common_scale_transforms(x1, x2))

    @cached_property
    def iT1(self) -> np.ndarray:
        return np.linalg.inv(self.T1)

    @cached_property
    def iT2(self) -> np.ndarray:
        return np.linalg.inv(self.T2)

    def points(self, x1: np.ndarray, x2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) pixel points of views 1 and 2 in the frame."""
        return apply_similarity(self.T1, x1), apply_similarity(self.T2, x2)

    def points1_to_pixels(self, x1n: np.ndarray) -> np.ndarray:
        """(N, 2) points of view 1 from the frame back to pixels."""
        return apply_similarity(self.iT1, x1n)

    def F_to_frame(self, F: np.ndarray) -> np.ndarray:
        return self.iT2.T @ F @ self.iT1

    def H_to_frame(self, H: np.ndarray) -> np.ndarray:
        return self.T2 @ H @ self.iT1

    def F_to_pixels(self, Fn: np.ndarray) -> np.ndarray:
        """F in pixels, normalized (unit norm, largest entry positive), from F_n."""
        return normalize_matrix(self.T2.T @ Fn @ self.T1)

    def H_to_pixels(self, Hn: np.ndarray) -> np.ndarray:
        """H in pixels, normalized, from H_n."""
        return normalize_matrix(self.iT2 @ Hn @ self.T1)

    def e2_to_pixels(self, en: np.ndarray) -> np.ndarray:
        """e2 in pixels (homogeneous unit vector, largest entry positive) from the frame's epipole."""
        return normalize_vector(self.iT2 @ en)
