"""fhgraph.plotting: confidence ellipses, epipolar-line bands (against Monte Carlo) and the plot."""

import sys

import numpy as np
import pytest
from scipy import stats

import fhgraph
from fhgraph import plotting
from fhgraph.plotting import (chi2_quantile, confidence_ellipse, epipolar_band, line_covariance, line_offset_std,
                              plot_epipole_uncertainty)
from fhgraph.simulate import simulate

IMAGE = dict(image_size=(512, 512), image_origin=(-256, -256))
BOX = (-256.0, 256.0, -256.0, 256.0)


@pytest.fixture(scope="module")
def near():
    """2 planes of 50 points, 50 off, sigma 1: the true epipole lies about 730 px from the centre."""
    sc = simulate(2, sigma=1.0, points_per_plane=50, off_plane_points=50, rng=1)
    return sc, fhgraph.estimate(sc.x1, sc.x2, sc.labels, method="joint")


@pytest.fixture
def agg():
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    yield plt
    plt.close("all")


@pytest.mark.parametrize("level", [0.5, 0.95, 0.999])
@pytest.mark.parametrize("cov", [[[4.0, 0.0], [0.0, 1.0]], [[30.0, -12.0], [-12.0, 9.0]], [[1e4, 3e3], [3e3, 2e3]]])
def test_confidence_ellipse_lies_on_the_chi2_contour(cov, level):
    m = np.array([12.5, -3.0])
    C = np.array(cov)
    pts = confidence_ellipse(m, C, level, n_points=64)
    assert pts.shape == (64, 2)
    d = pts - m
    q = np.einsum("ma,ab,mb->m", d, np.linalg.inv(C), d)
    np.testing.assert_allclose(q, stats.chi2.ppf(level, 2), rtol=0, atol=1e-9)
    # the points go once around the centre, in one direction
    step = np.diff(np.unwrap(np.arctan2(d[:, 1], d[:, 0])))
    assert np.all(step > 0) or np.all(step < 0)
    assert abs(step.sum()) < 2 * np.pi


@pytest.mark.parametrize("level", [0.1, 0.68, 0.95, 0.9999])
def test_chi2_quantile_matches_scipy(level):
    for dof in (1, 2):
        assert chi2_quantile(level, dof) == pytest.approx(stats.chi2.ppf(level, dof), rel=1e-12)


def test_misuse_names_the_argument():
    with pytest.raises(ValueError, match="level: expected a probability strictly between 0 and 1, got 1.0"):
        confidence_ellipse([0, 0], np.eye(2), 1.0)
    with pytest.raises(ValueError, match=r"cov: expected a finite \(2, 2\) matrix, got shape \(3, 3\)"):
        confidence_ellipse([0, 0], np.eye(3))
    with pytest.raises(ValueError, match="cov: expected a symmetric matrix"):
        confidence_ellipse([0, 0], [[1.0, 0.5], [0.0, 1.0]])
    with pytest.raises(ValueError, match="cov: expected a positive semi-definite matrix"):
        confidence_ellipse([0, 0], [[1.0, 0.0], [0.0, -1.0]])
    with pytest.raises(ValueError, match=r"mean: expected a finite \(2,\) point, got shape \(3,\)"):
        confidence_ellipse([0, 0, 1], np.eye(2))
    with pytest.raises(ValueError, match="dof: expected 1 or 2, got 3"):
        chi2_quantile(0.5, 3)


def test_line_covariance_is_the_kronecker_formula(near):
    sc, r = near
    C = r.covariance_F()
    x = sc.x1[:5]
    Cl = line_covariance(r.F, C, x)
    for i in range(5):
        J = np.kron(np.eye(3), np.append(x[i], 1.0)[None, :])  # l = (I3 kron x~^T) vec(F)
        np.testing.assert_allclose(J @ r.F.ravel(), r.F @ np.append(x[i], 1.0), rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(Cl[i], J @ C @ J.T, rtol=1e-12, atol=1e-20)


def test_line_offset_std_matches_finite_differences():
    rng = np.random.default_rng(3)
    l = np.array([0.3, -0.8, 40.0])
    A = rng.standard_normal((3, 3))
    Cl = 1e-6 * A @ A.T
    p = rng.uniform(-200, 200, (4, 2))

    def d(line):
        return (p @ line[:2] + line[2]) / np.hypot(line[0], line[1])

    G = np.column_stack([(d(l + 1e-6 * e) - d(l - 1e-6 * e)) / 2e-6 for e in np.eye(3)])
    expected = np.sqrt(np.einsum("sa,ab,sb->s", G, Cl, G))
    np.testing.assert_allclose(line_offset_std(l, Cl, p), expected, rtol=1e-6)


@pytest.mark.parametrize("method", ["joint", "separate"])
def test_band_agrees_with_monte_carlo_over_F(near, method):
    sc, _ = near
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=method)
    C = r.covariance_F()
    w, V = np.linalg.eigh(C)  # rank 7: sample along the non-null eigenvectors
    L = V * np.sqrt(np.clip(w, 0.0, None))
    rng = np.random.default_rng(7)
    Fs = (r.F.ravel() + rng.standard_normal((3000, 9)) @ L.T).reshape(-1, 3, 3)
    level = 0.95
    for i in (0, 60, 120):  # a point of plane 0, of plane 1 and one on no plane
        pts, normal, hw = epipolar_band(r.F, C, sc.x1[i], BOX, level=level, n_samples=7)
        l = r.F @ np.append(sc.x1[i], 1.0)
        np.testing.assert_allclose(pts @ l[:2] + l[2], 0.0, atol=1e-9 * np.linalg.norm(l))
        np.testing.assert_allclose(normal, l[:2] / np.linalg.norm(l[:2]))
        ls = Fs @ np.append(sc.x1[i], 1.0)
        d = (ls[:, :2] @ pts.T + ls[:, 2:]) / np.linalg.norm(ls[:, :2], axis=1)[:, None]  # (samples, S)
        mc_half = np.quantile(np.abs(d), level, axis=0)
        mc_std = d.std(axis=0)
        np.testing.assert_allclose(hw, mc_half, rtol=0.10)
        np.testing.assert_allclose(hw / np.sqrt(stats.chi2.ppf(level, 1)), mc_std, rtol=0.10)


def test_epipolar_band_misses_a_far_box(near):
    _, r = near
    assert epipolar_band(r.F, r.covariance_F(), [0.0, 0.0], (1e5, 1e5 + 10, 1e5, 1e5 + 10)) is None


def _gids(ax):
    artists = list(ax.lines) + list(ax.patches) + list(ax.collections) + list(ax.texts)
    out = {}
    for a in artists:
        out.setdefault(a.get_gid(), []).append(a)
    return out


def test_plot_near_epipole(near, agg):
    sc, r = near
    from matplotlib.axes import Axes

    ax = plot_epipole_uncertainty(r, sc.x1, sc.x2, n_lines=6, rng=0, **IMAGE)
    assert isinstance(ax, Axes)
    g = _gids(ax)
    assert len(g[plotting.GID_LINE]) == 6 and len(g[plotting.GID_BAND]) == 6
    assert len(g[plotting.GID_CHOSEN]) == 6 and len(g[plotting.GID_POINTS]) == 1
    assert len(g[plotting.GID_ELLIPSE]) == 1 and len(g[plotting.GID_EPIPOLE]) == 1
    assert len(g[plotting.GID_IMAGE]) == 1 and plotting.GID_ANNOTATION not in g
    np.testing.assert_allclose(g[plotting.GID_POINTS][0].get_offsets(), sc.x2)
    # the epipole and its whole ellipse are in view; y points down
    pe = r.e2[:2] / r.e2[2]
    ell = g[plotting.GID_ELLIPSE][0].get_xy()
    np.testing.assert_allclose(g[plotting.GID_EPIPOLE][0].get_xydata()[0], pe)
    (x0, x1), (y1, y0) = ax.get_xlim(), ax.get_ylim()
    assert y1 > y0
    assert x0 <= ell[:, 0].min() and ell[:, 0].max() <= x1 and y0 <= ell[:, 1].min() and ell[:, 1].max() <= y1
    d = ell[:-1] - pe  # Polygon closes the ring by repeating the first point
    q = np.einsum("ma,ab,mb->m", d, np.linalg.inv(r.covariance_e2()), d)
    np.testing.assert_allclose(q, stats.chi2.ppf(0.95, 2), atol=1e-6)
    # every line is F x1 of one of the points
    for line in g[plotting.GID_LINE]:
        xy = line.get_xydata()
        res = [np.abs(np.column_stack([xy, np.ones(len(xy))]) @ (r.F @ np.append(x, 1.0))).max()
               / np.linalg.norm((r.F @ np.append(x, 1.0))[:2]) for x in sc.x1]
        assert min(res) < 1e-6


def test_plot_far_epipole_is_annotated(agg):
    sc = simulate(1, sigma=1.0, motion="sideways", rng=5)  # epipole far outside the image
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    _, ax = agg.subplots()
    out = plot_epipole_uncertainty(r, sc.x1, sc.x2, ax=ax, n_lines=3, rng=1)
    assert out is ax
    g = _gids(ax)
    assert len(g[plotting.GID_LINE]) == 3 and plotting.GID_EPIPOLE not in g
    assert "outside the view" in g[plotting.GID_ANNOTATION][0].get_text()


class _AtInfinity:
    """A result whose pixel epipole covariance is refused, as for an epipole beyond 1e6 px."""

    def __init__(self, r):
        self._r = r
        self.F, self.e2, self.H = r.F, r.e2, r.H

    def covariance_F(self):
        return self._r.covariance_F()

    def covariance_e2(self, homogeneous=False):
        if not homogeneous:
            raise ValueError("covariance_e2: the epipole is at infinity")
        return self._r.covariance_e2(homogeneous=True)


def test_plot_epipole_at_infinity_uses_the_homogeneous_covariance(agg):
    sc = simulate(1, sigma=1.0, motion="sideways", rng=5)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    ax = plot_epipole_uncertainty(_AtInfinity(r), sc.x1, sc.x2, n_lines=2, rng=1, **IMAGE)
    g = _gids(ax)
    assert plotting.GID_ELLIPSE not in g and len(g[plotting.GID_LINE]) == 2
    text = g[plotting.GID_ANNOTATION][0].get_text()
    assert "far away" in text and "angular std" in text
    assert ax.get_xlim() == pytest.approx((-256 - 512 * 0.02, 256 + 512 * 0.02))


def test_plot_misuse(near, agg):
    sc, r = near
    with pytest.raises(ValueError, match="n_lines: expected a non-negative integer, got -1"):
        plot_epipole_uncertainty(r, sc.x1, sc.x2, n_lines=-1)
    with pytest.raises(ValueError, match=r"image_size: expected \(W, H\) positive pixels"):
        plot_epipole_uncertainty(r, sc.x1, sc.x2, image_size=(0, 10))
    with pytest.raises(ValueError, match="x1 and x2: expected the same number of points"):
        plot_epipole_uncertainty(r, sc.x1, sc.x2[:-1])
    lin = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method="linear")
    with pytest.raises(ValueError, match="method='linear' estimates carry no covariance"):
        plot_epipole_uncertainty(lin, sc.x1, sc.x2)


def test_missing_matplotlib_says_how_to_install(near, monkeypatch):
    sc, r = near
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)
    with pytest.raises(ImportError, match=r"pip install fhgraph\[plot\]"):
        plot_epipole_uncertainty(r, sc.x1, sc.x2)
