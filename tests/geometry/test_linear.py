import cv2
import numpy as np

from fhgraph.geometry import dlt_homography, eight_point, normalize_matrix
from fhgraph.simulate import simulate


def test_eight_point_exact_on_noise_free_scene():
    sc = simulate(0, sigma=0.0, off_plane_points=30, rng=1)
    F = eight_point(sc.x1, sc.x2)
    np.testing.assert_allclose(F, sc.F, atol=1e-10)
    assert np.linalg.matrix_rank(F, tol=1e-12) == 2


def test_dlt_exact_on_noise_free_plane():
    sc = simulate(1, sigma=0.0, rng=2)
    m = sc.labels == 0
    np.testing.assert_allclose(dlt_homography(sc.x1[m], sc.x2[m]), sc.H[0], atol=1e-10)


def test_eight_point_agrees_with_opencv_on_noisy_data():
    sc = simulate(0, sigma=1.0, off_plane_points=50, rng=3)
    Fcv, _ = cv2.findFundamentalMat(sc.x1, sc.x2, cv2.FM_8POINT)
    np.testing.assert_allclose(eight_point(sc.x1, sc.x2), normalize_matrix(Fcv), atol=1e-6)


def test_dlt_agrees_with_opencv_on_four_noisy_points():
    """With 4 points the DLT is exact interpolation: OpenCV's getPerspectiveTransform gives the same H."""
    sc = simulate(1, sigma=1.0, rng=4)
    m = np.flatnonzero(sc.labels == 0)[:4]
    Hcv = cv2.getPerspectiveTransform(sc.x1[m].astype(np.float32), sc.x2[m].astype(np.float32))
    np.testing.assert_allclose(dlt_homography(sc.x1[m], sc.x2[m]), normalize_matrix(Hcv), atol=1e-5)


def test_dlt_is_invariant_to_the_choice_of_pixel_frame():
    """Normalized DLT is covariant under similarities of the images (H&Z Sec. 4.4.4)."""
    sc = simulate(1, sigma=1.0, rng=4)
    m = sc.labels == 0
    S1 = np.array([[2.0, -0.5, 30.0], [0.5, 2.0, -7.0], [0, 0, 1.0]])
    S2 = np.array([[0.7, 0.0, 100.0], [0.0, 0.7, 50.0], [0, 0, 1.0]])
    y1 = sc.x1[m] @ S1[:2, :2].T + S1[:2, 2]
    y2 = sc.x2[m] @ S2[:2, :2].T + S2[:2, 2]
    H = dlt_homography(sc.x1[m], sc.x2[m])
    np.testing.assert_allclose(dlt_homography(y1, y2), normalize_matrix(S2 @ H @ np.linalg.inv(S1)), atol=1e-9)
