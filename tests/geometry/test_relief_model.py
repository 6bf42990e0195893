"""fhgraph/geometry/relief.py: the relief direction, its whitening and the variance-components estimate."""

import numpy as np
import pytest

from fhgraph.geometry import project
from fhgraph.geometry.relief import (
    estimate_relief,
    estimate_reliefs,
    plane_relief_parts,
    relief_components,
    relief_directions,
    relief_whitening,
    whitening_strength,
)
from fhgraph.geometry.sampson import HomographyTerm, sampson_H
from fhgraph.simulate import displace_relief, simulate


def plane_points(sc, k=0):
    m = sc.labels == k
    return sc.x1[m], sc.x2[m]


def test_noise_free_relief_lies_along_the_relief_direction_only():
    """Points displaced off their plane in depth keep their epipolar constraint: their homography
    residual has no component across the relief direction (to first order: here 1e-9 of it)."""
    for seed in range(5):
        sc = simulate(2, sigma=0.0, relief=1.0, rng=seed)
        x1, x2 = sc.x1_true[sc.labels == 0], sc.x2_true[sc.labels == 0]
        b, a = relief_components(HomographyTerm(x1, x2).residuals(sc.H[0]), relief_directions(sc.F, sc.H[0], x1, x2))
        assert np.abs(a).max() < 1e-6 * np.abs(b).max()
        # and the along component is the Sampson distance of (15) itself
        np.testing.assert_allclose(b * b, sampson_H(sc.H[0], x1, x2), rtol=1e-6)


def test_relief_directions_do_not_depend_on_which_view_is_called_1():
    """Swapping the views (F^T, H^-1) gives the same relief magnitudes: |b| agrees to first order."""
    sc = simulate(1, sigma=0.0, relief=0.5, rng=3)
    x1, x2 = sc.x1_true[sc.labels == 0], sc.x2_true[sc.labels == 0]
    b12, _ = relief_components(HomographyTerm(x1, x2).residuals(sc.H[0]), relief_directions(sc.F, sc.H[0], x1, x2))
    Hi = np.linalg.inv(sc.H[0])
    b21, _ = relief_components(HomographyTerm(x2, x1).residuals(Hi), relief_directions(sc.F.T, Hi, x2, x1))
    np.testing.assert_allclose(np.abs(b21), np.abs(b12), rtol=2e-2)


def test_plane_relief_parts_are_the_residuals_and_directions_of_each_plane():
    """All planes in one pass, each point under its own H: the same rows and directions (up to the
    arbitrary sign of u) as HomographyTerm.residuals and relief_directions plane by plane."""
    sc = simulate(3, sigma=1.0, relief=0.5, rng=7)
    m = sc.labels >= 0
    r, u = plane_relief_parts(sc.F, np.array([sc.H[k] for k in range(3)])[sc.labels[m]], sc.x1[m], sc.x2[m])
    for k in range(3):
        on = sc.labels[m] == k
        x1, x2 = plane_points(sc, k)
        np.testing.assert_allclose(r[:, on], HomographyTerm(x1, x2).residuals(sc.H[k]), rtol=1e-10, atol=1e-12)
        uk = relief_directions(sc.F, sc.H[k], x1, x2)
        np.testing.assert_allclose(np.abs(np.sum(u[on] * uk, axis=1)), 1.0, atol=1e-10)


def test_whitening_is_the_inverse_square_root_of_the_relief_covariance(rng):
    u = rng.normal(size=(20, 2))
    u /= np.linalg.norm(u, axis=1)[:, None]
    for ratio2 in (0.0, 0.3, 4.0, 1e6):
        W = relief_whitening(u, ratio2)
        C = np.eye(2) + ratio2 * u[:, :, None] * u[:, None, :]  # covariance in units of sigma^2
        np.testing.assert_allclose(np.einsum("iba,ibc,icd->iad", W, C, W), np.broadcast_to(np.eye(2), C.shape),
                                   atol=1e-9)
        assert whitening_strength(ratio2) == pytest.approx(1 - 1 / np.sqrt(1 + ratio2))


def _fitted_plane(sc, k=0):
    """Residuals of plane k at its own DLT-free true H and the true F (the estimate's use is tested in
    tests/test_relief.py; here the statistics alone): (2, N) rows and (N, 2) directions."""
    x1, x2 = plane_points(sc, k)
    return HomographyTerm(x1, x2).residuals(sc.H[k]), relief_directions(sc.F, sc.H[k], x1, x2)


def test_flat_planes_are_called_flat_at_the_test_level():
    """With the true H (nothing fitted: fitted=0) the test is exact up to the trim: a flat plane gets
    tau = 0 in about 99% of cases at level 0.99 (at least 97% in 600 planes)."""
    kept = []
    for seed in range(600):
        sc = simulate(1, sigma=1.0, points_per_plane=30, rng=seed)
        r, u = _fitted_plane(sc)
        kept.append(estimate_relief(r, u, 0.99, fitted=0).tau2 == 0)
    assert np.mean(kept) >= 0.97


def test_relief_is_found_and_measured_in_its_units():
    """tau = 1 px under 0.5 px noise with 40 points is found every time; its estimate is within 15%."""
    taus, noise = [], []
    for seed in range(60):
        sc = simulate(1, sigma=0.5, points_per_plane=40, relief=1.0, rng=seed)
        r, u = _fitted_plane(sc)
        e = estimate_relief(r, u, 0.99, fitted=0)
        assert e.tau2 > 0
        taus.append(np.sqrt(e.tau2))
        noise.append(np.sqrt(e.s2))
    assert np.median(taus) == pytest.approx(1.0, rel=0.1)
    assert np.median(noise) == pytest.approx(0.5, rel=0.1)  # the across scale is the noise alone


def test_a_few_gross_errors_do_not_make_a_flat_plane_rough():
    """3 of 30 points slid 15 sigma along their epipolar lines (a corner on an edge): trimmed."""
    false = 0
    for seed in range(100):
        sc = simulate(1, sigma=1.0, points_per_plane=30, rng=seed)
        x1, x2 = plane_points(sc)
        x2 = x2.copy()
        l2 = np.column_stack([x1, np.ones(len(x1))]) @ sc.F.T
        d = np.column_stack([l2[:, 1], -l2[:, 0]])
        d /= np.linalg.norm(d, axis=1)[:, None]
        x2[:3] += 15.0 * d[:3]
        e = estimate_relief(HomographyTerm(x1, x2).residuals(sc.H[0]), relief_directions(sc.F, sc.H[0], x1, x2),
                            0.99, fitted=0)
        false += e.tau2 > 0
        assert e.kept <= 28
    assert false <= 5


def test_shrinkage_keeps_flat_planes_flat_and_pulls_rough_ones_together(rng):
    sc = simulate(3, sigma=0.5, points_per_plane=25, relief=0.0, rng=4)
    flat = [_fitted_plane(sc, k) for k in range(3)]
    plain = [estimate_relief(r, u) for r, u in flat]
    pooled = estimate_reliefs(*zip(*flat))
    assert [p.tau2 == 0 for p in plain] == [p.tau2 == 0 for p in pooled]
    rough = simulate(3, sigma=0.5, points_per_plane=25, relief=1.0, rng=5)
    planes = [_fitted_plane(rough, k) for k in range(3)]
    alone = [estimate_relief(r, u, fitted=0) for r, u in planes]
    shrunk = estimate_reliefs(*zip(*planes), fitted=0)
    ratio = lambda es: np.log1p([e.ratio2 for e in es])  # log of (s^2 + tau^2) / s^2, what is shrunk
    assert all(e.tau2 > 0 for e in shrunk)
    assert np.ptp(ratio(shrunk)) <= np.ptp(ratio(alone)) + 1e-12
    pooled = np.log(sum(e.sum_b2 for e in alone) / sum(e.dof_b for e in alone)
                    / (sum(e.sum_a2 for e in alone) / sum(e.kept for e in alone)))
    assert np.all(np.abs(ratio(shrunk) - pooled) <= np.abs(ratio(alone) - pooled) + 1e-12)  # toward the pool


def _gaussian_plane(rng, n, tau=0.0, sigma=1.0):
    """(2, n) residual rows with along variance sigma^2 + tau^2 and across sigma^2 (nothing fitted)."""
    u = rng.normal(size=(n, 2))
    u /= np.linalg.norm(u, axis=1)[:, None]
    b = rng.normal(scale=np.hypot(sigma, tau), size=n)
    a = rng.normal(scale=sigma, size=n)
    return np.array([u[:, 0] * b - u[:, 1] * a, u[:, 1] * b + u[:, 0] * a]), u


def test_pooled_noise_keeps_small_flat_planes_flat_at_the_level(rng):
    """Four flat planes of 8 points per pair: each is called rough in about 1% of pairs at level 0.99
    (its along variance against the pair's pooled across variance, F(8, 32)); at most 2% of 2400."""
    rough = []
    for _ in range(600):
        planes = [_gaussian_plane(rng, 8) for _ in range(4)]
        rough += [e.tau2 > 0 for e in estimate_reliefs(*zip(*planes), 0.99, fitted=0)]
    assert np.mean(rough) <= 0.02


def test_pooled_noise_does_not_call_a_plane_rough_for_its_own_small_across_scale(rng):
    """A flat plane of 8 points whose across components happen to be small (a third of the noise)
    is rough against its own across scale but flat against the pair's; relief of 2 sigma on a plane
    of 8 is still found."""
    planes = [_gaussian_plane(rng, 30) for _ in range(3)]
    r, u = _gaussian_plane(rng, 8)
    b, a = relief_components(r, u)
    a = a / np.sqrt(np.mean(a * a)) / 3.0
    b = b / np.sqrt(np.mean(b * b))  # along variance exactly the noise's
    small = np.array([u[:, 0] * b - u[:, 1] * a, u[:, 1] * b + u[:, 0] * a])
    assert estimate_relief(small, u, 0.99, fitted=0).tau2 > 0
    assert estimate_reliefs(*zip(*planes, (small, u)), 0.99, fitted=0)[-1].tau2 == 0
    found = [estimate_reliefs(*zip(*[_gaussian_plane(rng, 30) for _ in range(3)], _gaussian_plane(rng, 8, 2.0)),
                              0.99, fitted=0)[-1].tau2 > 0 for _ in range(200)]
    assert np.mean(found) >= 0.7


def test_displace_relief_gives_the_requested_rms_sampson_distance():
    sc = simulate(2, sigma=0.0, rng=8)
    X = displace_relief(sc.X, sc.labels, sc.planes, sc.P1, sc.P2, sc.H, 0.4, np.random.default_rng(0))
    for k in sc.H:
        m = sc.labels == k
        rms = np.sqrt(np.mean(sampson_H(sc.H[k], project(sc.P1, X[m]), project(sc.P2, X[m]))))
        assert rms == pytest.approx(0.4, rel=1e-3)
    np.testing.assert_array_equal(X[sc.labels < 0], sc.X[sc.labels < 0])


def test_excess_is_the_shrunk_relief_of_every_plane(rng):
    """excess2 (what the covariance of a plane fitted as flat adds): tau2 where the test passed; for the
    other planes the same shrunk estimate, which averages near 0 on flat pairs and near tau^2 on rough ones."""
    flat, rough = [], []
    for _ in range(300):
        ests = estimate_reliefs(*zip(*[_gaussian_plane(rng, 20) for _ in range(3)]), 0.99, fitted=0)
        flat += [e.excess2 for e in ests]
        ests = estimate_reliefs(*zip(*[_gaussian_plane(rng, 20, tau=0.7) for _ in range(3)]), 0.99, fitted=0)
        assert all(e.tau2 == e.excess2 for e in ests if e.tau2 > 0)
        rough += [e.excess2 for e in ests if e.tau2 == 0]
    # flat: only the positive part of the pooled log-ratio's noise, E max(0, exp(Z) - 1) for Z ~ N(0, 4 / 60)
    z = np.random.default_rng(0).normal(scale=np.sqrt(4 / 60), size=200_000)
    assert np.mean(flat) == pytest.approx(np.mean(np.maximum(0.0, np.exp(z) - 1.0)), rel=0.3)
    assert len(rough) > 100 and np.mean(rough) == pytest.approx(0.49, rel=0.35)
