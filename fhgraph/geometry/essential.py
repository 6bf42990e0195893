"""Calibrated two-view geometry in pure numpy: E from F and K, its decomposition, cheirality, plane normals.

Conventions (OpenCV's ``recoverPose``): a point X in camera 1's frame is R X + t in camera 2's,
|t| = 1; E = [t]_x R, so m2^T E m1 = 0 for calibrated points m = K^-1 [x; 1]; F = K2^-T E K1^-1.
A plane k is n_k^T X = 1 (X in camera 1's frame, in units of the baseline |t|), so its
homography is H_k = K2 (R + t n_k^T) K1^-1 (H&Z Sec. 13.1; OpenCV's ``decomposeHomographyMat``
gives (R, t / d, N) with N^T X = d, that is t n^T = (t / d) N^T).
"""

from __future__ import annotations

import numpy as np

from .parameterization import skew

__all__ = ["intrinsics_from_camera", "relative_pose", "essential_from_F", "project_essential",
           "F_from_pose", "H_from_pose", "decompose_essential", "triangulate_depths", "select_pose",
           "normal_from_H", "decompose_homography", "nearest_rotation", "angle_deg", "rotation_angle_deg"]

_W = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def intrinsics_from_camera(P: np.ndarray, X: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K, R, t) of a finite camera P (3, 4) = lambda K [R | t] by RQ decomposition (H&Z Sec. 6.2.4):
    K upper triangular with positive diagonal and K[2, 2] = 1, R orthogonal. Without points R is a
    rotation (det +1); with (M, 3) points X seen by the camera the sign of P puts them in front
    (positive depth), and R has det -1 if the reconstruction is mirrored (the Corridor's is)."""
    P = np.asarray(P, dtype=float)
    if P.shape != (3, 4):
        raise ValueError(f"P: expected shape (3, 4), got {P.shape}")
    M = P[:, :3]
    if X is not None:
        if np.median(np.column_stack([X, np.ones(len(X))]) @ P[2]) < 0:
            P, M = -P, -M
    elif np.linalg.det(M) < 0:
        P, M = -P, -M
    # RQ of M from the QR of its flipped transpose
    Jf = np.eye(3)[::-1]
    Q, U = np.linalg.qr((Jf @ M).T)
    K = Jf @ U.T @ Jf
    R = Jf @ Q.T
    D = np.diag(np.sign(np.diag(K)))
    K, R = K @ D, D @ R
    t = np.linalg.solve(K, P[:, 3])
    scale = K[2, 2]
    return K / scale, R, t / scale


def relative_pose(P1: np.ndarray, P2: np.ndarray, X: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """(R, t unit, |t|) of camera 2 relative to camera 1 (X2 = R X1 + t) from two finite cameras;
    with (M, 3) world points X seen by both, the signs of P1, P2 put them in front (see
    :func:`intrinsics_from_camera`; R is a rotation also for a mirrored reconstruction)."""
    _, R1, t1 = intrinsics_from_camera(P1, X)
    _, R2, t2 = intrinsics_from_camera(P2, X)
    R = R2 @ R1.T
    t = t2 - R @ t1
    b = float(np.linalg.norm(t))
    return R, t / b, b


def nearest_rotation(M: np.ndarray) -> np.ndarray:
    """The rotation closest to M (3, 3) in the Frobenius norm (det +1)."""
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def project_essential(E: np.ndarray) -> np.ndarray:
    """The essential matrix closest to E (singular values (1, 1, 0)), Frobenius norm sqrt(2)."""
    U, _, Vt = np.linalg.svd(E)
    return U @ np.diag([1.0, 1.0, 0.0]) @ Vt


def essential_from_F(F: np.ndarray, K1: np.ndarray, K2: np.ndarray) -> np.ndarray:
    """E = K2^T F K1 (H&Z eq. 9.12) projected to the essential manifold (singular values 1, 1, 0)."""
    return project_essential(K2.T @ F @ K1)


def F_from_pose(R: np.ndarray, t: np.ndarray, K1: np.ndarray, K2: np.ndarray) -> np.ndarray:
    """F = K2^-T [t]_x R K1^-1 (not normalized)."""
    return np.linalg.inv(K2).T @ skew(t) @ R @ np.linalg.inv(K1)


def H_from_pose(R: np.ndarray, t: np.ndarray, n: np.ndarray, K1: np.ndarray, K2: np.ndarray) -> np.ndarray:
    """H = K2 (R + t n^T) K1^-1 (not normalized)."""
    return K2 @ (R + np.outer(t, n)) @ np.linalg.inv(K1)


def decompose_essential(E: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The four (R, t) with [t]_x R ~ E (H&Z Result 9.19), |t| = 1."""
    U, _, Vt = np.linalg.svd(E)
    if np.linalg.det(U) < 0:
        U = -U
    if np.linalg.det(Vt) < 0:
        Vt = -Vt
    Ra, Rb = U @ _W @ Vt, U @ _W.T @ Vt
    u3 = U[:, 2]
    return [(Ra, u3), (Ra, -u3), (Rb, u3), (Rb, -u3)]


def _calibrated(K: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(N, 3) calibrated rays K^-1 [x; 1] of (N, 2) pixels."""
    return np.column_stack([x, np.ones(len(x))]) @ np.linalg.inv(K).T


def triangulate_depths(R: np.ndarray, t: np.ndarray, m1: np.ndarray, m2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(z1, z2) (N,) depths with z2 m2 = z1 R m1 + t in the least-squares sense, for (N, 3) rays."""
    a = m1 @ R.T  # R m1
    # minimize |z1 a - z2 m2 + t|^2 over (z1, z2): 2x2 normal equations per point
    aa, bb, ab = np.sum(a * a, 1), np.sum(m2 * m2, 1), np.sum(a * m2, 1)
    at, bt = a @ t, m2 @ t
    det = aa * bb - ab**2
    det = np.where(np.abs(det) < 1e-300, 1e-300, det)
    z1 = (-at * bb + ab * bt) / det
    z2 = (aa * bt - ab * at) / det
    return z1, z2


def select_pose(E: np.ndarray, x1: np.ndarray, x2: np.ndarray, K1: np.ndarray, K2: np.ndarray):
    """(R, t, number of points in front of both cameras) of the decomposition of E that puts the
    most of the (N, 2) pixel matches in front of both cameras (cheirality, H&Z Sec. 9.6.3)."""
    m1, m2 = _calibrated(K1, x1), _calibrated(K2, x2)
    best = None
    for R, t in decompose_essential(E):
        z1, z2 = triangulate_depths(R, t, m1, m2)
        score = int(np.sum((z1 > 0) & (z2 > 0)))
        if best is None or score > best[2]:
            best = (R, t, score)
    return best


def normal_from_H(H: np.ndarray, R: np.ndarray, t: np.ndarray, K1: np.ndarray, K2: np.ndarray) -> np.ndarray:
    """n (3,) with K2^-1 H K1 ~ s (R + t n^T), by linear least squares in (s, s n) (4 unknowns)."""
    M = np.linalg.inv(K2) @ H @ K1
    M = M / np.linalg.norm(M)
    # vec(M) = s vec(R) + vec(t w^T), w = s n; vec(t w^T) (row-major) = kron(t, I3) w
    A = np.column_stack([R.ravel(), np.kron(t[:, None], np.eye(3))])
    x = np.linalg.lstsq(A, M.ravel(), rcond=None)[0]
    return x[1:] / x[0]


def decompose_homography(H: np.ndarray, K1: np.ndarray, K2: np.ndarray, x1: np.ndarray | None = None,
                         x2: np.ndarray | None = None) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Euclidean decompositions (R, t, n) of a plane homography, H ~ K2 (R + t n^T) K1^-1, |t| = 1.

    The SVD method of Ma, Soatto, Kosecka and Sastry ("An Invitation to 3-D Vision", Sec. 5.3.3):
    four solutions; with matches (N, 2) pixels x1, x2 on the plane, only those that put every point
    in front of both cameras (n^T m1 > 0; the sign of H is fixed so that H m1 ~ m2 with a positive
    factor), usually two. If K2^-1 H K1 is a rotation (no translation, or the plane at infinity),
    one solution (R, None, zeros(3)).
    """
    M = np.linalg.inv(K2) @ H @ K1
    s = np.linalg.svd(M, compute_uv=False)
    M = M / s[1]
    if x1 is not None:
        m1, m2 = _calibrated(K1, x1), _calibrated(K2, x2)
        if np.sum(np.einsum("ij,jk,ik->i", m2, M, m1)) < 0:
            M = -M
    elif np.linalg.det(M) < 0:
        M = -M
    U, S, Vt = np.linalg.svd(M.T @ M)
    s1, s3 = S[0], S[2]
    if s1 - s3 < 1e-12:
        return [(nearest_rotation(M), None, np.zeros(3))]
    V = Vt.T
    if np.linalg.det(V) < 0:
        V = -V
    v1, v2, v3 = V[:, 0], V[:, 1], V[:, 2]
    a, b, c = np.sqrt(max(1.0 - s3, 0.0)), np.sqrt(max(s1 - 1.0, 0.0)), np.sqrt(s1 - s3)
    out = []
    for u in ((a * v1 + b * v3) / c, (a * v1 - b * v3) / c):
        Uu = np.column_stack([v2, u, np.cross(v2, u)])
        Wu = np.column_stack([M @ v2, M @ u, np.cross(M @ v2, M @ u)])
        R = Wu @ Uu.T
        N = np.cross(v2, u)
        T = (M - R) @ N  # M = R + T N^T with |N| = 1
        for sgn in (1.0, -1.0):
            Ts, Ns = sgn * T, sgn * N
            b_len = np.linalg.norm(Ts)
            out.append((R, Ts / b_len, Ns * b_len))
    if x1 is not None:
        m1 = _calibrated(K1, x1)
        out = [(R, t, n) for R, t, n in out if np.all(m1 @ n > 0)]
    return out


def angle_deg(a: np.ndarray, b: np.ndarray, signed: bool = True) -> float:
    """Angle between two 3-vectors in degrees (``signed=False``: between the lines, at most 90)."""
    c = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
    if not signed:
        c = abs(c)
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def rotation_angle_deg(R1: np.ndarray, R2: np.ndarray) -> float:
    """The angle of the rotation R1^T R2, degrees."""
    c = (np.trace(R1.T @ R2) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
