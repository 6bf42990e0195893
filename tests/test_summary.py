"""TwoViewResult.summary() / repr (fhgraph/summary.py): the numbers it shows are the result's."""

import re

import numpy as np
import pytest

import fhgraph
from fhgraph.simulate import simulate
from fhgraph.summary import ellipse_axes, epipole_text, plane_counts_text


@pytest.fixture(scope="module")
def auto():
    sc = simulate(3, sigma=0.5, points_per_plane=40, off_plane_points=40, rng=11)
    rng = np.random.default_rng(2)
    x2 = sc.x2.copy()
    bad = rng.choice(len(x2), 15, replace=False)
    x2[bad] += rng.uniform(30, 80, (15, 2)) * rng.choice([-1, 1], (15, 2))
    return fhgraph.estimate(sc.x1, x2, None, sigma=0.5)


def numbers(line):
    return [float(v) for v in re.findall(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?", line)]


def test_summary_counts_match_the_result(auto):
    r = auto
    text = r.summary()
    lines = text.splitlines()
    assert 8 <= len(lines) <= 14 and repr(r) == r.summary(covariance=False) and "array(" not in text
    n_in = int(r.inliers.sum())
    on = int(np.sum(r.inliers & (r.labels >= 0)))
    assert f"{len(r.labels)} matches" in lines[0]
    assert numbers(lines[1]) == [n_in, on, n_in - on, len(r.labels) - n_in]
    assert len(r.labels) - n_in >= 15  # the outliers added are found
    plane_line = next(line for line in lines if "planes" in line)
    assert numbers(plane_line)[0] == len(r.H)
    assert numbers(plane_line)[1:] == [v for k in r.H for v in (k, int(np.sum(r.labels == k)))]
    assert f"sigma {r.sigma:.4g} px" in text
    assert f"after {r.iterations} iterations" in text and str(r.status) in text
    f_rows = [numbers(line.split("[")[1]) for line in lines if "[" in line]
    np.testing.assert_allclose(np.array(f_rows), r.F, rtol=1e-4, atol=1e-12)


def test_summary_epipole_and_its_ellipse(auto):
    r = auto
    e_line = r.summary().splitlines()[-1]
    pe = r.e2[:2] / r.e2[2]
    vals = numbers(e_line)
    np.testing.assert_allclose(vals[1:3], pe, atol=0.006)
    w = np.sqrt(np.linalg.eigvalsh(r.covariance_e2()))
    np.testing.assert_allclose(vals[4:6], [w[1], w[0]], rtol=2e-3)  # "1-sigma": after the 1 of 1-sigma
    assert "covariance" not in r.summary(covariance=False).splitlines()[-1] and "ellipse" not in \
        r.summary(covariance=False)


def test_linear_summary_says_there_is_no_covariance():
    sc = simulate(1, sigma=0.5, rng=3)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method="linear")
    text = r.summary()
    assert "no covariance" in text and "status linear" in text and "outliers 0" in text


def test_helpers():
    assert epipole_text([2.0, 4.0, 2.0]) == "(1.00, 2.00) px"
    assert epipole_text([0.0, 1.0, 0.0]) == "at infinity, direction (0.0000, 1.0000)"
    major, minor, ang = ellipse_axes([[4.0, 0.0], [0.0, 1.0]])
    assert (major, minor, abs(ang)) == (2.0, 1.0, 0.0)
    major, minor, ang = ellipse_axes([[1.0, 0.0], [0.0, 9.0]])
    assert (major, minor, ang) == (3.0, 1.0, 90.0)
    counts = {k: 10 + k for k in range(8)}
    lines = plane_counts_text(counts)
    assert len(lines) == 2 and lines[0].startswith("plane 0: 10 points, plane 1: 11") and "plane 7: 17" in lines[1]
    assert plane_counts_text({}) == ["none"]


def test_summary_of_an_automatic_estimate_gives_the_cost_of_its_labelling():
    """With sigma="auto" the last refinement runs on the flat plane cores, not on all the labelled inliers: the
    summary says so and gives the (16) cost of the returned labels, recomputed here from F, H and the labels."""
    from fhgraph.geometry import sampson_F, sampson_H

    sc = simulate(3, sigma=0.5, points_per_plane=40, off_plane_points=40, rng=11)
    r = fhgraph.estimate(sc.x1, sc.x2, None)
    own = np.where(r.labels == -1, sampson_F(r.F, sc.x1, sc.x2), 0.0)
    for k, H in r.H.items():
        own = np.where(r.labels == k, sampson_H(H, sc.x1, sc.x2), own)
    labelled = float(np.sum(own[r.inliers]))
    assert labelled > r.final_cost * (1 + 1e-6)  # the refinement's matches are a subset here
    line = next(line for line in r.summary().splitlines() if "as labelled" in line)
    assert numbers(line)[-2] == pytest.approx(labelled, rel=1e-3)  # the last number is the 2 of px^2
    sc1 = simulate(2, sigma=0.5, rng=4)
    assert "as labelled" not in fhgraph.estimate(sc1.x1, sc1.x2, sc1.labels).summary()
