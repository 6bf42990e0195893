"""fhgraph.plotting.plot_matches / save_matches_picture: the picture is written, its legend says what is drawn."""

import numpy as np
import pytest

import fhgraph
from fhgraph import plotting
from rendering import corner_scene

pytest.importorskip("matplotlib")


@pytest.fixture(scope="module")
def corner_estimate():
    sc = corner_scene(np.random.default_rng(7))
    m = fhgraph.match(*sc.images, max_features=600)
    return sc, m, fhgraph.estimate(m.x1, m.x2, None, sigma="estimate")


def _legend(ax):
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_picture_is_written_with_one_legend_entry_per_kind(tmp_path, corner_estimate):
    sc, m, r = corner_estimate
    from matplotlib.figure import Figure

    ax = Figure().add_subplot()
    plotting.plot_matches(r, m.x1, m.x2, *sc.images, ax=ax, n_lines=4)
    texts = _legend(ax)
    n_off = int(np.sum(r.inliers & (r.labels < 0)))
    n_out = int(np.sum(~r.inliers))
    e2 = r.e2[:2] / r.e2[2]
    inside = bool(np.all((e2 > -0.5) & (e2 < 511.5)))
    expected = [f"plane {k} ({int(np.sum(r.labels == k))})" for k in r.H]
    expected += [f"inlier on no plane ({n_off})"] * (n_off > 0) + [f"outlier ({n_out})"] * (n_out > 0)
    expected += ["epipolar lines"] + ["epipoles, 95% ellipse of e2"] * inside
    assert texts == expected
    lines = [a for a in ax.get_lines() if a.get_gid() == plotting.GID_LINE]
    assert 1 <= len(lines) <= 8  # 4 pairs, clipped to the images
    path = plotting.save_matches_picture(r, m.x1, m.x2, *sc.images, tmp_path / "sub" / "m.png")
    assert path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_linear_estimate_is_drawn_without_an_ellipse(corner_estimate):
    sc, m, r = corner_estimate
    from matplotlib.figure import Figure

    lin = fhgraph.estimate(m.x1, m.x2, r.labels, method="linear")
    ax = Figure().add_subplot()
    plotting.plot_matches(lin, m.x1, m.x2, *sc.images, ax=ax)
    assert not [a for a in ax.get_lines() if a.get_gid() == plotting.GID_ELLIPSE]
    # passing r.labels back keeps r's outliers (label -2) out: the legend counts them as outliers
    assert f"outlier ({int(np.sum(r.labels == -2))})" in " ".join(_legend(ax))


def test_plane_styles_stay_distinct_beyond_12_planes():
    styles = [plotting.plane_style(i) for i in range(76)]
    assert len(set(styles)) == 76
    assert len({c for c, _ in styles[:19]}) == 19
    assert not {"#FFFFFF", "#000000", "white", "black"} & set(plotting.PLANE_COLOURS)


def test_plot_matches_checks_its_arguments(corner_estimate):
    sc, m, r = corner_estimate
    with pytest.raises(ValueError, match="result: estimated from"):
        plotting.plot_matches(r, m.x1[:-1], m.x2[:-1], *sc.images)
    with pytest.raises(ValueError, match="n_lines"):
        plotting.plot_matches(r, m.x1, m.x2, *sc.images, n_lines=-1)
