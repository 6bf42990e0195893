"""fhgraph.geometry.essential against OpenCV (recoverPose, decomposeHomographyMat) and the cameras of simulated scenes."""

import cv2
import numpy as np
import pytest

from fhgraph.geometry import essential as ess
from fhgraph.simulate import simulate


def _truth(sc):
    """(K1, K2, R, t, b, {plane id: n}) of a simulated scene, n in camera 1's frame and baseline units."""
    K1, R1, t1 = ess.intrinsics_from_camera(sc.P1)
    K2, _, _ = ess.intrinsics_from_camera(sc.P2)
    R, t, b = ess.relative_pose(sc.P1, sc.P2)
    normals = {}
    for k, pi in sc.planes.items():  # pi^T [X; 1] = 0 in the world; X = R1^T (Xc - t1)
        a = R1 @ pi[:3]
        d = pi[:3] @ R1.T @ t1 - pi[3]
        normals[k] = a / d * b
    return K1, K2, R, t, b, normals


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_intrinsics_rq_reproduce_the_camera(seed):
    sc = simulate(1, sigma=0.0, rng=seed)
    K, R, t = ess.intrinsics_from_camera(sc.P1)
    P = K @ np.column_stack([R, t])
    assert np.allclose(P / np.linalg.norm(P), sc.P1 / np.linalg.norm(sc.P1), atol=1e-12)
    assert np.isclose(np.linalg.det(R), 1.0) and np.all(np.diag(K) > 0) and abs(K[1, 0]) < 1e-12


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_pose_from_F_matches_recoverPose(seed):
    sc = simulate(1, sigma=0.0, rng=seed)
    K1, K2, R, t, _, _ = _truth(sc)
    E = ess.essential_from_F(sc.F, K1, K2)
    Rs, ts, front = ess.select_pose(E, sc.x1, sc.x2, K1, K2)
    assert front == len(sc.x1)
    assert np.abs(Rs - R).max() < 1e-9 and np.abs(ts - t).max() < 1e-9
    # OpenCV with the same E (one K: map view 2 to view 1's intrinsics first)
    m2 = cv2.undistortPoints(sc.x2.reshape(-1, 1, 2), K2, None).reshape(-1, 2)
    x2_as_1 = m2 @ K1[:2, :2].T + K1[:2, 2]
    _, Rc, tc, _ = cv2.recoverPose(E, sc.x1, x2_as_1, K1)
    assert np.abs(Rc - Rs).max() < 1e-9 and np.abs(tc.ravel() - ts).max() < 1e-9


@pytest.mark.parametrize("seed", [0, 4])
def test_homography_convention_and_decomposition_match_opencv(seed):
    sc = simulate(2, sigma=0.0, rng=seed)
    K1, K2, R, t, _, normals = _truth(sc)
    for k, n in normals.items():
        H = sc.H[k]
        Hm = ess.H_from_pose(R, t, n, K1, K2)
        assert np.abs(Hm / np.linalg.norm(Hm) * np.sign(Hm.ravel() @ H.ravel()) - H / np.linalg.norm(H)).max() < 1e-12
        assert np.abs(ess.normal_from_H(H, R, t, K1, K2) - n).max() < 1e-9
        m = sc.labels == k
        sols = ess.decompose_homography(H, K1, K2, sc.x1[m], sc.x2[m])
        assert 1 <= len(sols) <= 2 and len(ess.decompose_homography(H, K1, K2)) == 4
        match = [s for s in sols if np.abs(s[0] - R).max() < 1e-9]
        assert len(match) == 1 and np.abs(match[0][1] - t).max() < 1e-9 and np.abs(match[0][2] - n).max() < 1e-9
        # OpenCV: H = R + (t/d) N^T, so (t/d) N^T = t n^T for its solution with our R
        M = np.linalg.inv(K2) @ H @ K1
        _, Rs, ts, Ns = cv2.decomposeHomographyMat(M / np.linalg.svd(M, compute_uv=False)[1], np.eye(3))
        cv = [np.outer(tc.ravel(), Nc.ravel()) for Rc, tc, Nc in zip(Rs, ts, Ns) if np.abs(Rc - R).max() < 1e-9]
        assert cv and min(np.abs(c - np.outer(t, n)).max() for c in cv) < 1e-9


def test_planes_behind_a_camera_are_rejected():
    sc = simulate(1, sigma=0.0, rng=7)
    K1, K2, *_ = _truth(sc)
    m = sc.labels == 0
    every = ess.decompose_homography(sc.H[0], K1, K2)
    kept = ess.decompose_homography(sc.H[0], K1, K2, sc.x1[m], sc.x2[m])
    m1 = np.column_stack([sc.x1[m], np.ones(m.sum())]) @ np.linalg.inv(K1).T
    assert len(kept) == 2 and all(np.all(m1 @ n > 0) for _, _, n in kept)
    assert sum(np.all(m1 @ n > 0) for _, _, n in every) == 2  # the other two put the plane behind camera 1


def test_pure_rotation_homography_has_one_decomposition():
    R = ess.nearest_rotation(np.eye(3) + 0.2 * np.random.default_rng(0).standard_normal((3, 3)))
    K = np.diag([400.0, 420.0, 1.0])
    sols = ess.decompose_homography(-3.0 * K @ R @ np.linalg.inv(K), K, K)
    assert len(sols) == 1 and sols[0][1] is None and np.abs(sols[0][0] - R).max() < 1e-12
