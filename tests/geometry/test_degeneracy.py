"""GRIC model selection of one homography against F (fhgraph.geometry.degeneracy.homography_selection)."""

import numpy as np
import pytest

from fhgraph.datasets import corridor
from fhgraph.geometry import dlt_homography, project, sampson_H
from fhgraph.geometry.degeneracy import gric, homography_selection
from fhgraph.simulate import simulate


def rotation_scene(seed: int, sigma: float, n: int = 100, degrees: float = 10.0):
    """Two cameras with one centre (camera 2 = camera 1 turned by ``degrees`` about a random axis),
    points of a simulated scene (half of them off its plane), noise sigma px."""
    rng = np.random.default_rng(seed)
    sc = simulate(1, sigma=0.0, points_per_plane=n // 2, off_plane_points=n - n // 2, rng=rng)
    f = np.linalg.norm(sc.P1[0, :3])
    K = np.diag([f, f, 1.0])
    a = rng.standard_normal(3)
    a /= np.linalg.norm(a)
    S = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    t = np.deg2rad(degrees)
    R = np.eye(3) + np.sin(t) * S + (1 - np.cos(t)) * S @ S
    P2 = K @ R @ np.linalg.inv(K) @ sc.P1
    x1 = sc.x1_true + sigma * rng.standard_normal((n, 2))
    x2 = project(P2, sc.X) + sigma * rng.standard_normal((n, 2))
    return x1, x2


def test_gric_is_torrs_formula():
    e2 = np.array([0.5, 2.0, 30.0])
    # rho(t) = t, or min(t, 2 (r - d)): with sigma 2, t = (0.125, 0.5, 7.5); d = 2 caps at 4
    n = 3
    assert gric(e2, 2.0, 2, 8) == pytest.approx(8.125 + np.log(4) * 2 * n + np.log(4 * n) * 8, rel=1e-14)
    assert gric(e2, 2.0, 2, 8, cap=True) == pytest.approx(4.625 + np.log(4) * 2 * n + np.log(4 * n) * 8, rel=1e-14)


@pytest.mark.parametrize("sigma", [0.5, 1.0, 2.0])
def test_planar_matches_select_the_homography(sigma):
    fired = [homography_selection(sc.x1, sc.x2, s).homography for seed in range(40)
             for sc in [simulate(1, sigma=sigma, points_per_plane=100, off_plane_points=0, rng=seed)]
             for s in (sigma,)]
    # expected power of GRIC at N = 100: sum(15) - sum(14) ~ chi2(N - 1) against N log 4 - log 4N (2.4 sd)
    assert np.mean(fired) >= 0.95


@pytest.mark.parametrize("sigma", [0.5, 1.0, 2.0])
def test_pure_rotation_selects_the_homography(sigma):
    fired = [homography_selection(*rotation_scene(seed, sigma), sigma).homography for seed in range(40)]
    assert np.mean(fired) >= 0.95


def test_estimated_sigma_on_planar_matches_mostly_selects_the_homography():
    # with sigma estimated from the F fit the test is a ratio of two noisy sums: less power
    fired = [homography_selection(sc.x1, sc.x2).homography for seed in range(40)
             for sc in [simulate(1, sigma=1.0, points_per_plane=200, off_plane_points=0, rng=seed)]]
    assert np.mean(fired) >= 0.9


def test_scenes_with_parallax_never_select_the_homography():
    """1-4 planes with 20 points each and 20 points off them, sigma 0.5-2 px, given or estimated;
    "with parallax": the noise-free points are at RMS >= 2 sigma from the best single homography
    (9 of 720 drawn scenes are not)."""
    n_scenes = 0
    for seed in range(30):
        for n_planes in (1, 2, 3, 4):
            for sigma in (0.5, 1.0, 2.0):
                sc = simulate(n_planes, sigma=sigma, rng=1000 * n_planes + seed)
                lam = sampson_H(dlt_homography(sc.x1_true, sc.x2_true), sc.x1_true, sc.x2_true).sum() / sigma**2
                if lam < 4 * len(sc.x1):
                    continue
                n_scenes += 1
                for s in (sigma, None):
                    sel = homography_selection(sc.x1, sc.x2, s)
                    assert not sel.homography, (seed, n_planes, sigma, s, sel)
    assert n_scenes >= 350


def test_corridor_pairs_never_select_the_homography():
    seq = corridor()
    n = 0
    for i in range(seq.n_views):
        for j in range(i + 1, seq.n_views):
            x1, x2, rows = seq.pair(i, j)
            if len(rows) < 20:
                continue
            n += 1
            for s in (0.5, 2.0, None):  # 2 px overstates the noise (about 0.3 px) four- to eightfold
                assert not homography_selection(x1, x2, s).homography, (i, j, s)
    assert n == 55


def test_an_overstated_sigma_is_capped_by_the_noise_of_the_F_fit():
    sc = simulate(2, sigma=0.5, rng=3)
    sel = homography_selection(sc.x1, sc.x2, 100.0)
    assert 0.5 < sel.sigma < 1.5 * 0.5 * 1.2  # 1.5 sigma_F, sigma_F within 20% of the true 0.5 px


def test_fewer_than_8_matches_is_a_value_error():
    sc = simulate(1, sigma=0.0, points_per_plane=4, off_plane_points=3, rng=0)
    with pytest.raises(ValueError, match="x1, x2: model selection between H and F needs at least 8 matches, got 7"):
        homography_selection(sc.x1, sc.x2)
