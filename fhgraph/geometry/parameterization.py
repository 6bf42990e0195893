"""Compatible parameterizations of F and the plane homographies H_k, and Algorithm 1.

Reduced form (eqs. 7 and 9; 9 + 3n parameters)::

    A_F = R placed in the rows other than j of a 3x3 matrix, row j zero
    F   = [e2]_x A_F          (= [e2]_{x,2} R, eq. 7)
    H_k = A_F - e2 v_k^T      (eq. 9)

Full form (eqs. 3 and 4; 12 + 3n parameters)::

    F   = [e2]_x A,   H_k = A - e2 vbar_k^T

Every H_k so built satisfies H_k^T F + F^T H_k = 0 (eq. 1) identically. The zero row j is chosen
once per estimate as the largest |e2_j| (footnote 3 and ERRATA), so an epipole at infinity works.
Vectorization is row-major (numpy ``ravel``) throughout; e2 is the ambient 3-vector (the factor layer
applies the tangent basis of the sphere).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

__all__ = [
    "skew",
    "left_null_vector",
    "embed_R",
    "reduced_F",
    "reduced_H",
    "reduced_jacobians",
    "full_F",
    "full_H",
    "full_jacobians",
    "R_from_F",
    "fit_v",
    "algorithm1",
    "reduced_to_full",
    "selection_matrix",
    "kron_I3",
]


def skew(a: np.ndarray) -> np.ndarray:
    """[a]_x (3, 3) with [a]_x b = a x b."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def left_null_vector(F: np.ndarray) -> np.ndarray:
    """Unit e2 with F^T e2 = 0: the left singular vector of the least singular value."""
    U, _, _ = np.linalg.svd(F)
    return U[:, 2].copy()


def _rows(j: int) -> list[int]:
    return [i for i in range(3) if i != j]


def embed_R(R: np.ndarray, j: int) -> np.ndarray:
    """A_F (3, 3): the two rows of R (flat (6,) or (2, 3)) in the rows other than j, row j zero."""
    A = np.zeros((3, 3))
    A[_rows(j)] = np.asarray(R).reshape(2, 3)
    return A


@lru_cache(maxsize=3)
def selection_matrix(j: int) -> np.ndarray:
    """d vec(A_F) / d R, (9, 6) (cached, read-only)."""
    S = np.zeros((9, 6))
    for r, i in enumerate(_rows(j)):
        for c in range(3):
            S[3 * i + c, 3 * r + c] = 1.0
    S.flags.writeable = False
    return S


_EYE3 = np.eye(3)


def kron_I3(M: np.ndarray) -> np.ndarray:
    """kron(M, I3) for a (3, 3) M: d vec(M X) / d vec(X) in row-major vec (faster than np.kron)."""
    return np.einsum("ab,cd->acbd", M, _EYE3).reshape(9, 9)


def reduced_F(e2: np.ndarray, R: np.ndarray, j: int) -> np.ndarray:
    """F = [e2]_x A_F (eq. 7)."""
    return skew(e2) @ embed_R(R, j)


def reduced_H(e2: np.ndarray, R: np.ndarray, v: np.ndarray, j: int) -> np.ndarray:
    """H = A_F - e2 v^T (eq. 9)."""
    return embed_R(R, j) - np.outer(e2, v)


def _dF_de(A: np.ndarray) -> np.ndarray:
    """d vec([e]_x A) / d e, (9, 3): column m is vec([E_m]_x A)."""
    D = np.zeros((3, 3, 3))  # (row a, column b, m)
    # [e]_x A rows: (e2 A3 - e3 A2, e3 A1 - e1 A3, e1 A2 - e2 A1)
    D[0, :, 1], D[0, :, 2] = A[2], -A[1]
    D[1, :, 0], D[1, :, 2] = -A[2], A[0]
    D[2, :, 0], D[2, :, 1] = A[1], -A[0]
    return D.reshape(9, 3)


def _dH_de(v: np.ndarray) -> np.ndarray:
    """d vec(-e v^T) / d e, (9, 3)."""
    D = np.zeros((3, 3, 3))
    D[0, :, 0] = D[1, :, 1] = D[2, :, 2] = -np.asarray(v)
    return D.reshape(9, 3)


def _dH_dv(e2: np.ndarray) -> np.ndarray:
    """d vec(-e v^T) / d v, (9, 3)."""
    return (-np.asarray(e2)[:, None, None] * _EYE3[None]).reshape(9, 3)


def reduced_jacobians(e2: np.ndarray, R: np.ndarray, vs: list[np.ndarray], j: int) -> dict:
    """Derivatives of vec(F) and vec(H_k) with respect to e2 (ambient), R (6) and v_k (3).

    Returns a dict with ``dF_de`` (9, 3), ``dF_dR`` (9, 6) and, per plane index k, ``dH_de[k]``
    (9, 3), ``dH_dR`` (9, 6, the same for every plane) and ``dH_dv[k]`` (9, 3).
    """
    A = embed_R(R, j)
    S = selection_matrix(j)
    return {
        "dF_de": _dF_de(A),
        "dF_dR": kron_I3(skew(e2)) @ S,
        "dH_de": [_dH_de(np.asarray(v)) for v in vs],
        "dH_dR": S,
        "dH_dv": [_dH_dv(e2) for _ in vs],
    }


def full_F(e2: np.ndarray, A: np.ndarray) -> np.ndarray:
    """F = [e2]_x A (eq. 4)."""
    return skew(e2) @ np.asarray(A).reshape(3, 3)


def full_H(e2: np.ndarray, A: np.ndarray, vbar: np.ndarray) -> np.ndarray:
    """H = A - e2 vbar^T (eq. 3)."""
    return np.asarray(A).reshape(3, 3) - np.outer(e2, vbar)


def full_jacobians(e2: np.ndarray, A: np.ndarray, vbars: list[np.ndarray]) -> dict:
    """As :func:`reduced_jacobians` for the full form, with ``dF_dA`` (9, 9) and ``dH_dA`` (9, 9)."""
    A = np.asarray(A).reshape(3, 3)
    return {
        "dF_de": _dF_de(A),
        "dF_dA": kron_I3(skew(e2)),
        "dH_de": [_dH_de(np.asarray(v)) for v in vbars],
        "dH_dA": np.eye(9),
        "dH_dv": [_dH_dv(e2) for _ in vbars],
    }


def R_from_F(F: np.ndarray, e2: np.ndarray, j: int) -> np.ndarray:
    """R (6,) with [e2]_x A_F = F in least squares (exact when F^T e2 = 0)."""
    C = skew(e2)[:, _rows(j)]  # [e2]_{x,2}: the two columns other than j
    if abs(e2[j]) >= 0.5 * np.abs(e2).max():
        # normal equations: det(C^T C) = e2_j^2 |e2|^2, well away from 0 for j = argmax |e2_j|
        return np.linalg.solve(C.T @ C, C.T @ F).ravel()
    R, *_ = np.linalg.lstsq(C, F, rcond=None)
    return R.ravel()


def fit_v(e2: np.ndarray, A_F: np.ndarray, H: np.ndarray) -> np.ndarray:
    """v (3,) from lambda H = A_F - e2 v^T, least squares over (lambda, v) (H has its own scale, sign).

    Closed form: for a given lambda the best v is (A_F - lambda H)^T e2 / |e2|^2, which leaves the
    part of A_F - lambda H orthogonal to e2 (P = I - e2 e2^T / |e2|^2); lambda fits P H to P A_F.
    """
    e2 = np.asarray(e2, dtype=float)
    ee = e2 @ e2
    PH = H - np.outer(e2, e2 @ H) / ee
    hh = np.vdot(PH, PH)
    if not hh > 1e-24 * np.vdot(H, H):  # H = e2 w^T: lambda is not determined (the minimum-norm fit)
        M = np.empty((9, 4))
        M[:, 0] = H.ravel()
        M[:, 1:] = (e2[:, None, None] * _EYE3[None]).reshape(9, 3)
        sol, *_ = np.linalg.lstsq(M, A_F.ravel(), rcond=None)
        return sol[1:]
    lam = np.vdot(PH, A_F) / hh
    return (A_F - lam * H).T @ e2 / ee


def algorithm1(F: np.ndarray, Hs: list[np.ndarray], j: int | None = None):
    """Algorithm 1 (Fig. 1): initial (e2, j, R, [v_k]) from a rank-2 F and homographies H_k.

    1) e2 = left null vector of F; j = argmax |e2_j| unless given. 2) A'_F = (I - e e^T) A_F and
    A_k = (I - e e^T) H_k (eqs. 10, 12), each normalized; A = their dominant left singular vector
    (sign-free). 3) R from A by eq. (8) with row j (ERRATA). 4) v_k by eq. (9) in least squares.
    The result is scaled so that ||A_F|| = 1.
    """
    e2 = left_null_vector(F)
    if j is None:
        j = int(np.argmax(np.abs(e2)))
    A_F = embed_R(R_from_F(F, e2, j), j)
    if Hs:
        P = np.eye(3) - np.outer(e2, e2)
        cols = [P @ A_F] + [P @ H for H in Hs]
        M = np.column_stack([c.ravel() / np.linalg.norm(c) for c in cols])
        U, _, _ = np.linalg.svd(M, full_matrices=False)
        A = U[:, 0].reshape(3, 3)
        # orient A like A'_F (only the sign of F is affected)
        if np.sum(A * cols[0]) < 0:
            A = -A
        A_F = A - np.outer(e2, A[j] / e2[j])
    A_F = A_F / np.linalg.norm(A_F)
    R = A_F[_rows(j)].ravel()
    vs = [fit_v(e2, A_F, H) for H in Hs]
    return e2, j, R, vs


def reduced_to_full(e2: np.ndarray, R: np.ndarray, vs: list[np.ndarray], j: int):
    """(A (9,), [vbar_k]) of the full form, for the unit epipole e2 / |e2|, giving the same F (up to
    the scale |e2|) and the same H_k, with e2^T A = 0.

    With u = e2 / |e2|: A = (I - u u^T) A_F and vbar_k = |e2| v_k - A_F^T u (the eta-shift of eq. 6).
    """
    A_F = embed_R(R, j)
    n = np.linalg.norm(e2)
    u = e2 / n  # H = A_F - e2 v^T = A_F - u (n v)^T
    A = A_F - np.outer(u, u @ A_F)
    vbars = [n * np.asarray(v) - A_F.T @ u for v in vs]
    return A.ravel(), vbars
