"""Tests of fhgraph/datasets/vgg.py (VGG multiview loader) and the bundled Corridor sequence."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from fhgraph.datasets import Sequence, corridor, load_vgg
from fhgraph.geometry import fundamental_from_cameras, project

CORRIDOR_CORNERS = [734, 735, 725, 652, 650, 636, 644, 642, 647, 710, 678]


@pytest.fixture(scope="module")
def seq() -> Sequence:
    return corridor()


# ------------------------------------------------------------------------------ bundled Corridor


def test_corridor_counts(seq):
    assert seq.name == "bt"
    assert seq.n_views == 11
    assert seq.view_names == [f"bt.{k:03d}" for k in range(11)]
    assert [len(c) for c in seq.corners] == CORRIDOR_CORNERS
    assert all(c.shape[1] == 2 and c.dtype == float for c in seq.corners)
    assert seq.tracks.shape == (737, 11)
    assert seq.points3d.shape == (737, 3)
    assert len(seq.P) == 11 and all(P.shape == (3, 4) for P in seq.P)
    # 4035 observations; track lengths 3: 341, 5: 146, 7: 88, 9: 58, 11: 104 (SOURCE.md)
    assert np.count_nonzero(seq.tracks >= 0) == 4035
    lengths = np.bincount((seq.tracks >= 0).sum(axis=1), minlength=12)
    assert {k: int(n) for k, n in enumerate(lengths) if n} == {3: 341, 5: 146, 7: 88, 9: 58, 11: 104}


def test_corridor_reprojection_rms(seq):
    squared = []
    for i in range(seq.n_views):
        rows = np.flatnonzero(seq.tracks[:, i] >= 0)
        Xh = np.column_stack([seq.points3d[rows], np.ones(len(rows))]) @ seq.P[i].T
        assert np.all(Xh[:, 2] > 0)  # in front of the camera in every view
        r = project(seq.P[i], seq.points3d[rows]) - seq.corners[i][seq.tracks[rows, i]]
        squared.append((r**2).sum(axis=1))
    rms = np.sqrt(np.concatenate(squared).mean())
    assert 0.5 < rms < 0.6  # 0.554 px in SOURCE.md


def epipolar_rms(F, x1, x2):
    """RMS of the symmetric point-to-epipolar-line distances, pixels."""
    X1 = np.column_stack([x1, np.ones(len(x1))])
    X2 = np.column_stack([x2, np.ones(len(x2))])
    l2, l1 = X1 @ F.T, X2 @ F
    e = np.einsum("ij,ij->i", X2, l2)
    d = np.concatenate([e / np.hypot(l2[:, 0], l2[:, 1]), e / np.hypot(l1[:, 0], l1[:, 1])])
    return np.sqrt(np.mean(d**2))


def test_corridor_pair_matches_the_cameras(seq):
    x1, x2, rows = seq.pair(0, 1)
    assert len(rows) == 409 and x1.shape == x2.shape == (409, 2)
    assert np.all(np.diff(rows) > 0)
    np.testing.assert_array_equal(x1, seq.corners[0][seq.tracks[rows, 0]])
    F = fundamental_from_cameras(seq.P[0], seq.P[1])
    rms = epipolar_rms(F, x1, x2)
    assert rms < 0.3  # 0.268 px in SOURCE.md
    # the order of the views matters (forward motion: F is nearly skew, so only by a factor ~7)
    assert epipolar_rms(F, x2, x1) > 5 * rms
    assert epipolar_rms(F, x1, np.roll(x2, 1, axis=0)) > 10.0  # and so does the pairing
    y1, y2, rows_swapped = seq.pair(1, 0)
    np.testing.assert_array_equal(rows_swapped, rows)
    np.testing.assert_array_equal(y1, x2)
    np.testing.assert_array_equal(y2, x1)
    # far-apart views share fewer points
    assert len(seq.pair(0, 10)[2]) == 104


def test_corridor_images(seq):
    assert seq.image_size == (512, 512)
    assert all(p is not None and p.parent.name == "images" and p.suffix == ".png" for p in seq.image_paths)
    img = seq.image(4)
    assert img.shape == (512, 512) and img.dtype == np.uint8
    np.testing.assert_array_equal(img, cv2.imread(str(seq.image_paths[4]), cv2.IMREAD_GRAYSCALE))


def test_sequence_arrays_are_read_only(seq):
    with pytest.raises(ValueError, match="read-only"):
        seq.tracks[0, 0] = 5
    with pytest.raises(ValueError, match="read-only"):
        seq.corners[0][0, 0] = 1.0
    with pytest.raises(AttributeError):
        seq.name = "other"
    x1, _, _ = seq.pair(0, 1)
    x1[0, 0] = -1.0  # pair returns copies
    assert seq.corners[0].min() >= 0.0


def test_pair_checks_view_indices(seq):
    with pytest.raises(ValueError, match=r"j: view index must be in 0..10, got 11"):
        seq.pair(0, 11)
    with pytest.raises(ValueError, match=r"i: view index must be in 0..10, got -1"):
        seq.pair(-1, 0)
    with pytest.raises(TypeError, match="i: expected an int view index, got float"):
        seq.pair(0.0, 1)


# ------------------------------------------------------------------------------ small fixtures


def write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


CORNERS = [
    "10 20\n11.5 21.25\n30 40\n",  # view 0: 3 corners
    "1 2\n3 4\n",  # view 1: 2 corners
    "100.5 200.5\n7 8\n9 10\n11 12\n",  # view 2: 4 corners
]
NVIEW = "0 1 *\n* 0 3\n2 * 0\n1 1 2\n"  # 4 tracks over 3 views
TRACKS = np.array([[0, 1, -1], [-1, 0, 3], [2, -1, 0], [1, 1, 2]])
P3D = "0 0 5\n1 0 5\n0 1 5\n1 1 6\n"


def camera_text(k: int) -> str:
    P = np.hstack([np.eye(3), [[k], [0.0], [0.0]]])
    return "\n".join(" ".join(f"{v:.17g}" for v in row) for row in P) + "\n"


def make_set(directory: Path, prefix: str | None, numbers, *, cameras=True, p3d=True) -> list[str]:
    """Write a 3-view VGG set; returns the view stems in view order."""
    stem = "" if prefix is None else f"{prefix}."
    stems = []
    for k, (num, text) in enumerate(zip(numbers, CORNERS)):
        write(directory / f"{stem}{num}.corners", text)
        if cameras:
            write(directory / f"{stem}{num}.P", camera_text(k))
        stems.append(f"{stem}{num}")
    write(directory / f"{stem}nview-corners", NVIEW)
    if p3d:
        write(directory / f"{stem}p3d", P3D)
    return stems


def gray(W: int, H: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, size=(H, W), dtype=np.uint8)


def check_content(s: Sequence) -> None:
    assert s.n_views == 3
    np.testing.assert_array_equal(s.tracks, TRACKS)
    assert s.tracks.dtype == np.int64
    np.testing.assert_array_equal(s.corners[0], [[10, 20], [11.5, 21.25], [30, 40]])
    np.testing.assert_array_equal(s.corners[1], [[1, 2], [3, 4]])
    np.testing.assert_array_equal(s.corners[2], [[100.5, 200.5], [7, 8], [9, 10], [11, 12]])


def test_no_prefix_numbered_from_001_images_beside(tmp_path):
    d = tmp_path / "house"
    stems = make_set(d, None, ["001", "002", "003"])
    img0, img1 = gray(40, 30, 0), gray(40, 30, 1)
    cv2.imwrite(str(d / "001.png"), img0)
    cv2.imwrite(str(d / "002.png"), img1)
    s = load_vgg(d)
    assert s.name == "house"  # no prefix: the directory name
    assert s.view_names == stems == ["001", "002", "003"]
    check_content(s)
    for k in range(3):
        np.testing.assert_array_equal(s.P[k], np.hstack([np.eye(3), [[k], [0.0], [0.0]]]))
    np.testing.assert_array_equal(s.points3d, [[0, 0, 5], [1, 0, 5], [0, 1, 5], [1, 1, 6]])
    assert s.image_size == (40, 30)  # (W, H)
    assert s.image_paths == [d / "001.png", d / "002.png", None]
    np.testing.assert_array_equal(s.image(1), img1)
    with pytest.raises(FileNotFoundError, match=r"view 2 \(003\): no image file"):
        s.image(2)


def test_star_entries_and_pair(tmp_path):
    make_set(tmp_path, "seq", ["000", "001", "002"])
    s = load_vgg(tmp_path)
    x1, x2, rows = s.pair(0, 2)  # tracks 2 and 3 are seen in views 0 and 2; 0 and 1 are not
    np.testing.assert_array_equal(rows, [2, 3])
    np.testing.assert_array_equal(x1, [[30, 40], [11.5, 21.25]])
    np.testing.assert_array_equal(x2, [[100.5, 200.5], [9, 10]])
    x1, x2, rows = s.pair(1, 2)
    np.testing.assert_array_equal(rows, [1, 3])
    np.testing.assert_array_equal(x1, [[1, 2], [3, 4]])
    np.testing.assert_array_equal(x2, [[11, 12], [9, 10]])


def test_prefix_numbered_from_000_images_in_subfolder_as_pgm(tmp_path):
    stems = make_set(tmp_path, "bt", ["000", "001", "002"])
    images = [gray(33, 21, k) for k in range(3)]
    for stem, img in zip(stems, images):
        (tmp_path / "images").mkdir(exist_ok=True)
        cv2.imwrite(str(tmp_path / "images" / f"{stem}.pgm"), img)
    s = load_vgg(tmp_path)
    assert s.name == "bt"
    assert s.view_names == ["bt.000", "bt.001", "bt.002"]
    check_content(s)
    assert s.image_size == (33, 21)
    assert s.image_paths == [tmp_path / "images" / f"{st}.pgm" for st in stems]
    np.testing.assert_array_equal(s.image(2), images[2])


def test_image_beside_is_preferred_and_jpg_and_commented_pgm_headers(tmp_path):
    stems = make_set(tmp_path, "bt", ["000", "001", "002"])
    (tmp_path / "images").mkdir()
    cv2.imwrite(str(tmp_path / "images" / f"{stems[0]}.png"), gray(50, 20, 0))
    cv2.imwrite(str(tmp_path / f"{stems[0]}.jpg"), gray(50, 20, 1))
    img = gray(50, 20, 2)
    (tmp_path / f"{stems[1]}.pgm").write_bytes(b"P5\n# a comment line\n50 20\n255\n" + img.tobytes())
    s = load_vgg(tmp_path)
    assert s.image_paths == [tmp_path / f"{stems[0]}.jpg", tmp_path / f"{stems[1]}.pgm", None]
    assert s.image_size == (50, 20)
    np.testing.assert_array_equal(s.image(1), img)
    assert s.image(0).shape == (20, 50)


def test_views_are_sorted_numerically(tmp_path):
    # lexicographic order would put 10 first; the numeric order is 8, 9, 10
    stems = make_set(tmp_path, "s", ["8", "9", "10"])
    s = load_vgg(tmp_path)
    assert s.view_names == stems == ["s.8", "s.9", "s.10"]
    check_content(s)
    np.testing.assert_array_equal(s.P[2][:, 3], [2.0, 0.0, 0.0])


def test_cameras_and_points_are_optional(tmp_path):
    make_set(tmp_path, "x", ["000", "001", "002"], cameras=False, p3d=False)
    s = load_vgg(tmp_path)
    assert s.P is None and s.points3d is None
    assert s.image_size is None and s.image_paths == [None, None, None]
    check_content(s)


def test_prefix_selects_among_several_sets(tmp_path):
    make_set(tmp_path, "a", ["000", "001", "002"])
    make_set(tmp_path, "b", ["001", "002", "003"])
    with pytest.raises(ValueError, match=r"several sequences \(prefixes 'a', 'b'\); pass prefix="):
        load_vgg(tmp_path)
    assert load_vgg(tmp_path, prefix="b").view_names == ["b.001", "b.002", "b.003"]
    with pytest.raises(ValueError, match="prefix: no 'c' .corners files"):
        load_vgg(tmp_path, prefix="c")


# ------------------------------------------------------------------------------ malformed input


@pytest.fixture
def good(tmp_path) -> Path:
    make_set(tmp_path, "seq", ["000", "001", "002"])
    return tmp_path


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        ("seq.001.corners", "1 2\n3 4 5\n", "seq.001.corners: line 2: expected 2 numbers (x y), got 3 columns"),
        ("seq.001.corners", "1 2\n\n3 abc\n", "seq.001.corners: line 3: 'abc' is not a number"),
        ("seq.000.corners", "1 nan\n2 3\n4 5\n", "seq.000.corners: line 1: 'nan' is not a finite number"),
        ("seq.002.P", "1 0 0 0\n0 1 0 0\n", "seq.002.P: expected 3 rows of 4 numbers (a 3x4 camera), got 2 rows"),
        ("seq.002.P", "1 0 0\n0 1 0 0\n0 0 1 0\n", "seq.002.P: line 1: expected 4 numbers"),
        ("seq.nview-corners", "0 1 *\n0 1\n", "seq.nview-corners: line 2: expected 3 entries (one per view), got 2"),
        ("seq.nview-corners", "0 1 *\n1.5 * *\n", "seq.nview-corners: line 2, column 1 (view seq.000): '1.5' is not a corner index"),
        ("seq.nview-corners", "0 -1 *\n", "seq.nview-corners: line 1, column 2 (view seq.001): '-1' is not a corner index"),
        (
            "seq.nview-corners",
            "0 1 *\n* 2 3\n",
            "seq.nview-corners: line 2, column 2 (view seq.001): corner index 2 is out of range of "
            "seq.001.corners, which has 2 corners",
        ),
        ("seq.p3d", "0 0 5\n1 0 5\n", "seq.p3d: has 2 points but seq.nview-corners has 4 rows"),
        ("seq.p3d", "0 0 5\n1 0\n0 1 5\n1 1 6\n", "seq.p3d: line 2: expected 3 numbers (X Y Z), got 2 columns"),
    ],
)
def test_malformed_files_name_file_and_line(good, name, text, message):
    (good / name).write_text(text)
    with pytest.raises(ValueError, match=re.escape(message)):
        load_vgg(good)


def test_missing_files(good):
    (good / "seq.001.P").unlink()
    with pytest.raises(ValueError, match=re.escape("seq.001.P: missing (the other views have P files)")):
        load_vgg(good)
    write(good / "seq.001.P", camera_text(1))
    write(good / "seq.007.P", camera_text(7))
    with pytest.raises(ValueError, match=re.escape("seq.007.P: camera of a view without a corners file")):
        load_vgg(good)
    (good / "seq.007.P").unlink()
    (good / "seq.nview-corners").unlink()
    with pytest.raises(ValueError, match=re.escape("seq.nview-corners: missing")):
        load_vgg(good)


def test_no_vgg_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="no VGG multiview files"):
        load_vgg(tmp_path)
    write(tmp_path / "notes.txt", "hello\n")
    with pytest.raises(FileNotFoundError, match="no VGG multiview files"):
        load_vgg(tmp_path)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_vgg(tmp_path / "nowhere")
    with pytest.raises(NotADirectoryError, match="is not a directory"):
        load_vgg(tmp_path / "notes.txt")
    with pytest.raises(TypeError, match="directory: expected a str or os.PathLike, got int"):
        load_vgg(3)
    write(tmp_path / "seq.000.P", camera_text(0))
    with pytest.raises(ValueError, match=re.escape("no <prefix>.<NNN>.corners files, but found seq.000.P")):
        load_vgg(tmp_path)


def test_duplicate_view_numbers(good):
    write(good / "seq.1.corners", "1 2\n")
    with pytest.raises(ValueError, match=re.escape("seq.001.corners and seq.1.corners have the same view number 1")):
        load_vgg(good)


def test_images_of_different_sizes(good):
    cv2.imwrite(str(good / "seq.000.png"), gray(20, 10, 0))
    cv2.imwrite(str(good / "seq.001.png"), gray(21, 10, 0))
    with pytest.raises(ValueError, match=re.escape("image size (21, 10) differs from (20, 10)")):
        load_vgg(good)
