"""fhgraph.match on rendered photos with a known homography / F (tests/rendering.py), and its input checks."""

import cv2
import numpy as np
import pytest

import fhgraph
from fhgraph.metrics import zhang_distance
from rendering import SIZE, corner_scene, texture

H_TRUE = np.array([[0.92, 0.08, 18.0], [-0.05, 1.03, 9.0], [1.2e-4, -1.5e-4, 1.0]])


def transfer(H, x):
    y = np.c_[x, np.ones(len(x))] @ H.T
    return y[:, :2] / y[:, 2:]


@pytest.fixture(scope="module")
def plane_pair():
    tex = texture(np.random.default_rng(5))
    return tex, cv2.warpPerspective(tex, H_TRUE, (SIZE, SIZE))


@pytest.fixture(scope="module")
def corner():
    return corner_scene(np.random.default_rng(7))


N_FEATURES = 800  # keeps a match under 0.3 s


@pytest.fixture(scope="module")
def sift(plane_pair):
    return fhgraph.match(*plane_pair, max_features=N_FEATURES)


def test_sift_matches_agree_with_the_homography(sift):
    m = sift
    assert m.x1.dtype == np.float64 and m.x1.shape == m.x2.shape and m.ratio.shape == (len(m.x1),)
    assert len(m.x1) > 300
    d = np.linalg.norm(transfer(H_TRUE, m.x1) - m.x2, axis=1)
    assert np.median(d) < 0.3
    assert np.mean(d < 1.0) > 0.95
    assert np.all((m.ratio >= 0) & (m.ratio < 0.8))


def test_orb_matches_agree_with_the_homography_to_a_few_px(plane_pair):
    m = fhgraph.match(*plane_pair, detector="orb", max_features=1500)
    d = np.linalg.norm(transfer(H_TRUE, m.x1) - m.x2, axis=1)
    assert len(m.x1) > 300 and np.median(d) < 1.5 and np.mean(d < 3.0) > 0.9


def test_matches_are_one_to_one_mutual_and_deterministic(plane_pair, sift):
    a = sift
    b = fhgraph.match(*plane_pair, max_features=N_FEATURES)
    assert all(np.array_equal(u, v) for u, v in zip(a, b))
    for x in (a.x1, a.x2):
        assert len(np.unique(np.round(x * 1000), axis=0)) == len(x)
    loose = fhgraph.match(*plane_pair, cross_check=False, max_features=N_FEATURES)
    assert len(loose.x1) >= len(a.x1)
    tight = fhgraph.match(*plane_pair, ratio=0.5, max_features=N_FEATURES)
    assert len(tight.x1) < len(a.x1) and np.all(tight.ratio < 0.5)


def test_paths_colour_and_float_images_give_the_same_matches(tmp_path, plane_pair, sift):
    a, b = plane_pair
    cv2.imwrite(str(tmp_path / "a.png"), a)
    cv2.imwrite(str(tmp_path / "b.png"), b)
    ref = sift
    for i1, i2 in ((tmp_path / "a.png", str(tmp_path / "b.png")),
                   (np.dstack([a] * 3), np.dstack([b] * 3)),
                   (a / 255.0, b / 255.0)):
        m = fhgraph.match(i1, i2, max_features=N_FEATURES)
        assert np.array_equal(m.x1, ref.x1) and np.array_equal(m.x2, ref.x2)


def test_max_size_matches_in_full_resolution_pixels(plane_pair):
    """Image 2 is image 1 shrunk by exactly 2 (area averaging), so with max_size = its size image 1 is
    shrunk to the same pixels: every match must map pixel centres, x2 = (x1 + 0.5) / 2 - 0.5, exactly
    (a mapping x1 / 2 would be 0.25 px off, one without the shrink a sub-pixel spread)."""
    big = cv2.resize(plane_pair[0], (2 * SIZE, 2 * SIZE - 100), interpolation=cv2.INTER_CUBIC)
    small = cv2.resize(big, (SIZE, SIZE - 50), interpolation=cv2.INTER_AREA)
    m = fhgraph.match(big, small, max_size=SIZE, max_features=N_FEATURES)
    assert len(m.x1) > 300
    assert np.abs(m.x2 - ((m.x1 + 0.5) / 2.0 - 0.5)).max() < 1e-9
    assert m.x1[:, 0].max() > SIZE and m.x1[:, 1].max() > SIZE - 50  # in image 1's own pixels
    same = fhgraph.match(*plane_pair, max_size=SIZE, max_features=N_FEATURES)  # images that fit: unchanged
    ref = fhgraph.match(*plane_pair, max_features=N_FEATURES)
    assert np.array_equal(same.x1, ref.x1) and np.array_equal(same.x2, ref.x2)


def test_max_size_on_a_warped_plane_keeps_the_homography(plane_pair):
    """Both photos at twice the resolution, matched at half of it: the matches still follow the true
    homography in full-resolution pixels."""
    S = np.diag([2.0, 2.0, 1.0])
    H2 = S @ H_TRUE @ np.linalg.inv(S)
    a = cv2.resize(plane_pair[0], (2 * SIZE, 2 * SIZE), interpolation=cv2.INTER_CUBIC)
    b = cv2.warpPerspective(a, H2, (2 * SIZE, 2 * SIZE))
    m = fhgraph.match(a, b, max_size=SIZE, max_features=N_FEATURES)
    d = np.linalg.norm(transfer(H2, m.x1) - m.x2, axis=1)
    assert len(m.x1) > 300 and np.median(d) < 0.6 and np.mean(d < 2.0) > 0.95


def test_bad_input_names_the_argument(tmp_path, plane_pair):
    a, b = plane_pair
    with pytest.raises(ValueError, match="detector"):
        fhgraph.match(a, b, detector="surf")
    with pytest.raises(ValueError, match="ratio"):
        fhgraph.match(a, b, ratio=1.5)
    with pytest.raises(TypeError, match="max_features"):
        fhgraph.match(a, b, max_features=10.5)
    with pytest.raises(ValueError, match="max_size: expected an int >= 64"):
        fhgraph.match(a, b, max_size=32)
    with pytest.raises(TypeError, match="max_size"):
        fhgraph.match(a, b, max_size=1000.0)
    with pytest.raises(FileNotFoundError, match="image2"):
        fhgraph.match(a, tmp_path / "missing.png")
    (tmp_path / "bad.png").write_text("not an image")
    with pytest.raises(ValueError, match="image1: OpenCV cannot read"):
        fhgraph.match(tmp_path / "bad.png", b)
    with pytest.raises(ValueError, match="image1: expected shape"):
        fhgraph.match(np.zeros((20, 20, 2)), b)
    with pytest.raises(TypeError, match="image2"):
        fhgraph.match(a, [1, 2, 3])


def test_a_blank_image_gives_no_matches(plane_pair):
    m = fhgraph.match(plane_pair[0], np.zeros((SIZE, SIZE), np.uint8), max_features=N_FEATURES)
    assert m.x1.shape == (0, 2) and m.ratio.shape == (0,)


def test_matches_of_a_rendered_corner_lie_on_its_two_planes(corner):
    m = fhgraph.match(*corner.images, max_features=600)
    px = np.clip(np.rint(m.x1).astype(int), 0, SIZE - 1)
    owner = corner.plane_map[px[:, 1], px[:, 0]]
    for k in (0, 1):
        d = np.linalg.norm(transfer(corner.H[k], m.x1[owner == k]) - m.x2[owner == k], axis=1)
        assert (owner == k).sum() > 80 and np.median(d) < 0.3 and np.mean(d < 1.0) > 0.9


def test_estimate_from_matches_of_a_rendered_corner_finds_both_walls_and_F(corner):
    """A pair no parameter was tuned on: two textured walls, F and H from the cameras."""
    m = fhgraph.match(*corner.images, max_features=600)
    r = fhgraph.estimate(m.x1, m.x2, None, sigma="estimate")
    px = np.clip(np.rint(m.x1).astype(int), 0, SIZE - 1)
    owner = corner.plane_map[px[:, 1], px[:, 0]]
    assert len(r.H) == 2
    found = sorted(np.bincount(owner[r.labels == k], minlength=2).argmax() for k in r.H)
    assert found == [0, 1]
    for k in r.H:
        sel = r.labels == k
        assert np.mean(owner[sel] == np.bincount(owner[sel]).argmax()) > 0.95 and sel.sum() > 50
    assert zhang_distance(r.F, corner.F, (SIZE, SIZE)) < 1.0
    magsac, _ = cv2.findFundamentalMat(m.x1, m.x2, cv2.USAC_MAGSAC, 1.0, 0.999, 10000)
    assert zhang_distance(r.F, corner.F, (SIZE, SIZE)) < zhang_distance(magsac, corner.F, (SIZE, SIZE))


@pytest.mark.parametrize("detector", ["sift", "orb"])
def test_keypoints_are_where_the_pixels_are_under_a_half_turn(plane_pair, detector):
    """Image 2 is image 1 turned by 180 degrees, exactly (pixel (u, v) -> (W-1-u, H-1-v)), so every
    correct match has x2 = (W-1, H-1) - x1. OpenCV's SIFT keypoints are 0.25 px off in x and y at
    every octave (its doubled first octave; opencv/opencv#23123) and ORB's up to 0.6 px at its
    coarser pyramid levels: uncorrected, x1 + x2 - (W-1, H-1) is 0.5 px (SIFT) or up to 1.2 px (ORB),
    the same in x and y for every match of a level. (A shift common to both images is no harmless
    change of origin: it moves F and the pose when the cameras turn.)"""
    a = plane_pair[0][:, 40:]  # not square: the two axes are checked with different sizes
    b = np.ascontiguousarray(a[::-1, ::-1])
    m = fhgraph.match(a, b, detector=detector, max_features=1500)
    assert len(m.x1) > 300
    h, w = a.shape
    d = m.x1 + m.x2 - np.array([w - 1.0, h - 1.0])
    good = np.linalg.norm(d, axis=1) < 2.0
    assert good.mean() > 0.9
    if detector == "sift":  # sub-pixel positions: symmetric to a few thousandths of a pixel
        assert np.abs(np.median(d[good], axis=0)).max() < 0.01
    else:  # integer positions of the levels: the same positions, exactly, on both sides
        assert np.quantile(np.abs(d[good]), 0.9) < 1e-6


def test_the_half_turn_holds_through_max_size(plane_pair):
    """The keypoint correction composes with the shrink of max_size: photos twice the size, matched at
    half of it, still give x2 = (W-1, H-1) - x1 for an exact half turn, in full-resolution pixels."""
    a = cv2.resize(plane_pair[0], (2 * SIZE, 2 * SIZE - 80), interpolation=cv2.INTER_CUBIC)
    b = np.ascontiguousarray(a[::-1, ::-1])
    m = fhgraph.match(a, b, max_size=SIZE, max_features=N_FEATURES)
    h, w = a.shape
    d = m.x1 + m.x2 - np.array([w - 1.0, h - 1.0])
    good = np.linalg.norm(d, axis=1) < 4.0
    assert len(m.x1) > 300 and good.mean() > 0.9
    assert np.abs(np.median(d[good], axis=0)).max() < 0.02
