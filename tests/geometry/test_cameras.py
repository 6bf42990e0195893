import numpy as np
import pytest

from fhgraph.geometry import fundamental_from_cameras, homography_from_plane, project
from fhgraph.metrics import compatibility, epipolar_error, transfer_error


def cameras(rng):
    P1 = np.hstack([np.eye(3), np.zeros((3, 1))]) + 0.1 * rng.normal(size=(3, 4))
    P2 = P1 + 0.5 * rng.normal(size=(3, 4))
    return P1, P2


def test_fundamental_from_cameras_satisfies_epipolar_constraint(rng):
    P1, P2 = cameras(rng)
    X = rng.normal(size=(50, 3)) + [0, 0, 8]
    F = fundamental_from_cameras(P1, P2)
    assert epipolar_error(F, project(P1, X), project(P2, X)) < 1e-9
    assert np.linalg.norm(F) == pytest.approx(1.0)


def test_homography_from_plane_maps_plane_points_and_is_compatible(rng):
    P1, P2 = cameras(rng)
    n = rng.normal(size=3)
    pi = np.append(n, -n @ [0, 0, 8])
    a = np.cross(n, [1, 0, 0])
    b = np.cross(n, a)
    X = np.array([0, 0, 8]) + rng.normal(size=(30, 1)) * a + rng.normal(size=(30, 1)) * b
    H = homography_from_plane(P1, P2, pi)
    assert transfer_error(H, project(P1, X), project(P2, X)) < 1e-9
    assert compatibility(H, fundamental_from_cameras(P1, P2)) < 1e-10


def test_fundamental_from_cameras_rejects_bad_shapes():
    with pytest.raises(ValueError, match=r"P1 and P2: expected \(3, 4\)"):
        fundamental_from_cameras(np.eye(3), np.eye(3))
