"""Homographies of plane hypotheses: compatible with F (H&Z Result 13.6) or free (4-point DLT).

* :func:`compatible_homography` - H = A - e2 v^T compatible with F from >= 3 matches (public API);
* :func:`compatible_batch`, :func:`dlt4_batch` - batches of minimal-sample hypotheses for RANSAC;
* :func:`compatible_fit`, :func:`fit_plane` - a plane's H refitted to its matches.

All but :func:`compatible_homography` work in a common-scale normalized frame (points X1 (n, 3)
homogeneous with last coordinate 1, x2 (n, 2)).
"""

from __future__ import annotations

import numpy as np

from .. import _checks as chk
from ..errors import DegenerateError
from ..geometry import (
    common_scale_transforms,
    dlt_homography,
    homography_residuals,
    left_null_vector,
    normalize_matrix,
    skew,
    to_homogeneous,
)

__all__ = ["common_frame", "compatible_batch", "compatible_fit", "compatible_homography", "dlt4_batch", "dlt_fit",
           "fit_plane"]


def common_frame(x1, x2, F=None):
    """(X1 (N, 3) homogeneous, x2n (N, 2), Fn (3, 3) unit norm or None, T1, T2, s): the (N, 2) pixel matches
    and F (if given) in the frame of :func:`fhgraph.geometry.common_scale_transforms` (each view centred, one
    scale s for both), where the plane searches and compatible fits work."""
    T1, T2, s = common_scale_transforms(x1, x2)
    X1 = to_homogeneous(x1) @ T1.T
    x2n = (to_homogeneous(x2) @ T2.T)[:, :2]
    Fn = None
    if F is not None:
        Fn = np.linalg.inv(T2).T @ F @ np.linalg.inv(T1)
        Fn /= np.linalg.norm(Fn)
    return X1, x2n, Fn, T1, T2, s


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.cross of 3-vectors along the last axis (broadcast), written out: numpy's own does the same
    products and differences in the same order (the same values) with several times its overhead on
    the small batches of plane detection."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def compatible_batch(A: np.ndarray, e2: np.ndarray, X1: np.ndarray, X2: np.ndarray):
    """Compatible H (K, 3, 3) from K triples of homogeneous points X1, X2 (K, 3, 3), and validity (K,).

    Each match gives x2 x (A x1) = (v^T x1)(x2 x e2), so v^T x1 = b with b as in Result 13.6. A
    triple is invalid when its view-1 points are collinear (M singular) or a view-2 point is at the
    epipole (no constraint).
    """
    c = _cross(X2, X1 @ A.T)
    d = _cross(X2, e2)
    dd = np.einsum("kij,kij->ki", d, d)
    scale = np.einsum("kij,kij->ki", X2, X2) * float(e2 @ e2)
    ok = np.all(dd > 1e-12 * scale, axis=1)
    b = np.einsum("kij,kij->ki", c, d) / np.where(dd > 0, dd, 1.0)
    det = np.linalg.det(X1)
    ok &= np.abs(det) > 1e-12 * np.prod(np.linalg.norm(X1, axis=2), axis=1)
    M = np.where(ok[:, None, None], X1, np.eye(3))
    v = np.linalg.solve(M, b[:, :, None])[:, :, 0]
    H = A[None] - e2[None, :, None] * v[:, None, :]
    return H, ok


def compatible_fit(A: np.ndarray, e2: np.ndarray, X1: np.ndarray, x2: np.ndarray, steps: int = 3):
    """H = A - e2 v^T (3, 3) fitted to n >= 3 matches: algebraic v, then Gauss-Newton on (15) over v.

    X1 (n, 3) homogeneous, x2 (n, 2), one frame. The Gauss-Newton steps minimize the sum of Sampson
    errors (15) over the 3 parameters v (Jacobian: that of :func:`homography_residuals` with
    respect to vec(H) times d vec(H) / d v = -e2 (x) I); a step is kept only when it lowers the cost.
    Returns None when the matches do not determine v.
    """
    X2 = np.column_stack([x2, np.ones(len(x2))])
    c = _cross(X2, X1 @ A.T)
    d = _cross(X2, e2)
    dd = np.einsum("ij,ij->i", d, d)
    use = dd > 1e-12 * np.einsum("ij,ij->i", X2, X2) * float(e2 @ e2)
    if use.sum() < 3:
        return None
    M = X1[use] * np.sqrt(dd[use])[:, None]
    rhs = np.einsum("ij,ij->i", c[use], d[use]) / np.sqrt(dd[use])
    sv = np.linalg.svd(M, compute_uv=False)
    if sv[2] <= 1e-10 * sv[0]:
        return None
    v = np.linalg.lstsq(M, rhs, rcond=None)[0]
    x1 = X1[:, :2] / X1[:, 2:3]
    H = A - np.outer(e2, v)
    r, J = homography_residuals(H, x1, x2, jacobian=True)
    cost = float(np.sum(r * r))
    for _ in range(steps):
        Jv = -np.einsum("nmab,a->nmb", J.reshape(len(x1), 2, 3, 3), e2).reshape(-1, 3)
        dv = np.linalg.lstsq(Jv, -r.ravel(), rcond=None)[0]
        H_new = A - np.outer(e2, v + dv)
        r_new, J_new = homography_residuals(H_new, x1, x2, jacobian=True)
        c_new = float(np.sum(r_new * r_new))
        if not np.isfinite(c_new) or c_new >= cost:
            break
        v, H, r, J, done, cost = v + dv, H_new, r_new, J_new, c_new > (1.0 - 1e-6) * cost, c_new
        if done:
            break
    return H


def compatible_homography(F, x1, x2) -> np.ndarray:
    """The homography compatible with F through >= 3 matches (H&Z Result 13.6).

    With A = [e2]_x F, every H = A - e2 v^T is compatible with F (H^T F skew-symmetric, eq. 1), and
    each match gives one linear equation v^T x1_i = b_i, b_i = (x2_i x (A x1_i))^T (x2_i x e2) /
    ||x2_i x e2||^2. Three matches whose view-1 points are not collinear determine v; with more, v is
    the least-squares solution of these equations weighted by ||x2_i x e2|| (the algebraic error
    x2 x (H x1), not a geometric one), in a common-scale normalized frame.

    Args:
        F: (3, 3) fundamental matrix, x2^T F x1 = 0, pixels.
        x1, x2: (N, 2) pixel coordinates in views 1 and 2, N >= 3, consistent with F (each x2_i on the
            epipolar line F x1_i); the part of x2_i along its epipolar line is what fixes v.

    Returns:
        H: (3, 3), x2 ~ H x1 in pixels, unit Frobenius norm, entry of largest magnitude positive.

    Raises:
        ValueError: fewer than 3 matches; :class:`fhgraph.DegenerateError` when the view-1 points are
        collinear or every view-2 point lies at the epipole.
    """
    F = chk.check_matrix3(F, "F")
    x1, x2 = chk.check_pair(x1, x2)
    if len(x1) < 3:
        raise ValueError(f"x1, x2: a compatible homography needs at least 3 matches, got {len(x1)}")
    X1, x2n, Fn, T1, T2, _ = common_frame(x1, x2, F)
    e2 = left_null_vector(Fn)
    Hn = compatible_fit(skew(e2) @ Fn, e2, X1, x2n, steps=0)
    if Hn is None:
        raise DegenerateError("x1, x2: the compatible homography is not determined: the view-1 points are "
                              "collinear, or fewer than 3 view-2 points lie away from the epipole")
    return normalize_matrix(np.linalg.solve(T2, Hn @ T1))


def dlt4_batch(X1: np.ndarray, X2: np.ndarray):
    """Homographies (K, 3, 3) through K quadruples of homogeneous points (K, 4, 3), and validity (K,).

    Invalid when three of the four points are collinear in either view.
    """
    K = len(X1)
    z = np.zeros((K, 4, 3))
    u, v, w = X2[..., 0:1], X2[..., 1:2], X2[..., 2:3]
    r1 = np.concatenate([z, -w * X1, v * X1], axis=2)
    r2 = np.concatenate([w * X1, z, -u * X1], axis=2)
    M = np.concatenate([r1, r2], axis=1)  # (K, 8, 9)
    _, _, Vt = np.linalg.svd(M)
    H = Vt[:, -1].reshape(K, 3, 3)
    ok = np.ones(K, bool)
    for X in (X1, X2):
        n = np.prod(np.linalg.norm(X, axis=2), axis=1) ** 0.75
        for tri in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)):
            ok &= np.abs(np.linalg.det(X[:, tri])) > 1e-9 * n
    return H, ok


def dlt_fit(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """The normalized DLT H (3, 3) of n >= 4 matches x1, x2 (n, 2), unit norm (H&Z Algorithm 4.2):
    :func:`fhgraph.geometry.dlt_homography` with its null vector from the 9 x 9 normal matrix
    (``gram=True``; Hartley-normalized, so its condition stays far from double precision's limit):
    the refits of plane detection run hundreds of times, and a multi-threaded BLAS QR of a tall M
    was measured at 7 ms where this takes 0.05 ms."""
    return dlt_homography(x1, x2, gram=True)


def fit_plane(X1, x2, A, e2, refit):
    """Refit of a plane's H to its matches: compatible with F (A, e2 given, refit "compatible") or DLT."""
    if A is not None and refit == "compatible":
        return compatible_fit(A, e2, X1, x2)
    return dlt_fit(X1[:, :2], x2)
