import numpy as np
import pytest

from fhgraph.metrics import epipolar_error, transfer_error
from fhgraph.simulate import simulate


@pytest.mark.parametrize("n_planes", [0, 1, 4])
def test_protocol_properties(n_planes):
    sc = simulate(n_planes, sigma=1.5, rng=n_planes)
    assert len(sc.x1) == 20 * n_planes + 20
    assert np.abs(np.vstack([sc.x1_true, sc.x2_true])).max() == pytest.approx(256.0)
    assert [int((sc.labels == k).sum()) for k in range(n_planes)] == [20] * n_planes
    assert epipolar_error(sc.F, sc.x1_true, sc.x2_true) < 1e-9
    for k, H in sc.H.items():
        m = sc.labels == k
        assert transfer_error(H, sc.x1_true[m], sc.x2_true[m]) < 1e-9
        pi = sc.planes[k]
        assert np.abs(sc.X[m] @ pi[:3] + pi[3]).max() < 1e-12
    noise = np.vstack([sc.x1 - sc.x1_true, sc.x2 - sc.x2_true])
    assert 1.2 < noise.std() < 1.8
    for P in (sc.P1, sc.P2):  # in front of both cameras
        assert (np.column_stack([sc.X, np.ones(len(sc.X))]) @ P[2] > 0).all()


def test_plane_normals_within_70_degrees_of_both_views():
    for seed in range(5):
        sc = simulate(3, sigma=0.0, rng=seed)
        for k, pi in sc.planes.items():
            c = sc.X[sc.labels == k].mean(axis=0)
            for P in (sc.P1, sc.P2):
                C = np.linalg.svd(P)[2][-1]
                d = C[:3] / C[3] - c
                assert abs(pi[:3] @ d) / np.linalg.norm(d) >= np.cos(np.deg2rad(70)) - 1e-12


def test_sideways_motion_puts_the_epipole_at_infinity():
    sc = simulate(2, sigma=0.0, motion="sideways", rng=3)
    e2 = np.linalg.svd(sc.F)[0][:, 2]
    assert abs(e2[2]) < 1e-12


def test_seeded_and_with_noise():
    a, b = simulate(2, rng=7), simulate(2, rng=7)
    np.testing.assert_array_equal(a.x1, b.x1)
    c = a.with_noise(0.0)
    np.testing.assert_array_equal(c.x1, a.x1_true)


def test_bad_arguments():
    with pytest.raises(ValueError, match="motion: expected 'general' or 'sideways'"):
        simulate(1, motion="forward")
    with pytest.raises(ValueError, match="n_planes: expected a non-negative integer"):
        simulate(-1)
    for args in ((0,), (2,)):  # no points at all: 0 planes and none off them, or planes of 0 points
        with pytest.raises(ValueError, match="the scene would have no points"):
            simulate(*args, points_per_plane=0 if args[0] else 20, off_plane_points=0)
