"""Point matches between two photos: OpenCV SIFT (or ORB) features, the ratio test and mutual nearest neighbours.

This is the detection layer's way in from images (it uses OpenCV, never GTSAM). What it returns is
what :func:`fhgraph.estimate` takes with ``labels=None``: raw matches, outliers included.
"""

from __future__ import annotations

import numbers
import os
from typing import NamedTuple

import numpy as np

from ._checks import check_choice, check_int, plain

__all__ = ["Matches", "match", "load_gray", "DETECTORS"]

#: the detectors :func:`match` knows
DETECTORS = ("sift", "orb")


class Matches(NamedTuple):
    """Matches between two images (unpacks as ``x1, x2, ratio = fhgraph.match(a, b)``).

    x1, x2: (N, 2) float64 pixel coordinates in images 1 and 2 (x right, y down, the centre of the
    top-left pixel at (0, 0), the convention of OpenCV's geometry functions; OpenCV's SIFT and ORB
    keypoints are corrected to it: :data:`SIFT_OFFSET`, :func:`_orb_points`); row i of one matches
    row i of the other.
    ratio: (N,) float64, the distance to the nearest descriptor of image 2 over the distance to the
    second nearest (Lowe's ratio, in [0, 1); smaller is more distinctive).
    """

    x1: np.ndarray
    x2: np.ndarray
    ratio: np.ndarray


def load_gray(image, name: str = "image") -> np.ndarray:
    """An image as a 2-D uint8 array.

    Args:
        image: a path (str or os.PathLike) of a file OpenCV reads, or an array: (H, W) grey,
            (H, W, 3) RGB or (H, W, 4) RGBA (as matplotlib, imageio and PIL give them; an array from
            ``cv2.imread`` is BGR, which changes the grey levels only slightly), of dtype uint8,
            uint16 (0..65535) or float (0..1 when its maximum is at most 1, else 0..255).
        name: the argument's name for error messages.

    Raises:
        FileNotFoundError: the path does not exist. ValueError: OpenCV cannot decode the file, or the
        array has the wrong shape or non-finite values. TypeError: neither a path nor an array.
    """
    import cv2

    if isinstance(image, (str, os.PathLike)):
        path = os.fspath(image)
        if not os.path.isfile(path):
            raise FileNotFoundError(f"{name}: no such image file: {path}")
        img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise ValueError(f"{name}: OpenCV cannot read the image file {path}")
        return img
    if isinstance(image, bytes) or not hasattr(image, "__array__"):
        raise TypeError(f"{name}: expected an image path or an (H, W[, 3 or 4]) array, got {type(image).__name__}")
    a = np.asarray(image)
    if a.dtype == bool or not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
        raise TypeError(f"{name}: expected an image array of integers or floats, got dtype {a.dtype}")
    if not (a.ndim == 2 or (a.ndim == 3 and a.shape[2] in (1, 3, 4))):
        raise ValueError(f"{name}: expected shape (H, W), (H, W, 3) or (H, W, 4), got {a.shape}")
    if a.shape[0] < 8 or a.shape[1] < 8:
        raise ValueError(f"{name}: expected an image of at least 8 x 8 pixels, got {a.shape[1]} x {a.shape[0]}")
    if np.issubdtype(a.dtype, np.floating):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name}: expected finite pixel values, got NaN or inf")
        scale = 255.0 if a.max() <= 1.0 else 1.0
        a = np.clip(np.rint(a * scale), 0, 255).astype(np.uint8)
    elif a.dtype == np.uint16:
        a = (a // 257).astype(np.uint8)
    elif a.dtype != np.uint8:
        a = np.clip(a, 0, 255).astype(np.uint8)
    if a.ndim == 3:
        if a.shape[2] == 1:
            a = a[:, :, 0]
        else:
            a = cv2.cvtColor(np.ascontiguousarray(a), cv2.COLOR_RGB2GRAY if a.shape[2] == 3 else cv2.COLOR_RGBA2GRAY)
    return np.ascontiguousarray(a)


#: the offset (pixels, in x and in y) of the keypoints of OpenCV's SIFT with its default scale pyramid:
#: the image is doubled by pixel-centre-aligned linear interpolation (pixel i of the doubled image is at
#: (i - 0.5) / 2 of the original), but keypoints are mapped back as i / 2 (opencv/opencv issue #23123,
#: open). Measured on rendered photos: 0.250 at every octave (180-degree turns of an image, 10,000
#: keypoints); corrected, the median transfer error of SIFT matches under their planes' exact homographies
#: drops from 0.101 to 0.082 px (``tests/test_matching.py`` checks the half turn).
SIFT_OFFSET = 0.25


def _features(img: np.ndarray, detector: str, max_features: int):
    """(keypoints (N, 2) in pixels with the centre of the top-left pixel at 0, descriptors, norm)."""
    import cv2

    if detector == "sift":
        # the legacy pyramid, asked for by name (OpenCV's default, whose offset is known exactly); its
        # "precise" upscaling has no offset but finds other keypoints (4% fewer matches on the harder
        # rendered pairs of benchmarks/bench_rendered.py, F less accurate on them: not used)
        det = cv2.SIFT_create(nfeatures=max_features, enable_precise_upscale=False)
        kps, desc = det.detectAndCompute(img, None)
        pts = np.array([k.pt for k in kps], dtype=np.float64).reshape(-1, 2) - SIFT_OFFSET
        return pts, desc, cv2.NORM_L2
    det = cv2.ORB_create(nfeatures=max_features)
    kps, desc = det.detectAndCompute(img, None)
    return _orb_points(kps, img.shape, det.getScaleFactor()), desc, cv2.NORM_HAMMING


def _orb_points(kps, shape, factor: float) -> np.ndarray:
    """ORB keypoints in the pixels of the image. ORB finds a keypoint at integer pixel i of pyramid
    level L, an image of round(W / f^L) x round(H / f^L) pixels resized from the one above with
    pixel centres aligned, and reports it at i f^L. Pixel i of that level is at (i + 0.5) W / W_L -
    0.5 of the image (the centre-aligned maps of the levels compose to that map of
    :func:`_full_resolution`), up to 0.6 px from i f^L (0.1 px at level 1, 0.62 at level 3 of a
    512-pixel image; those positions are inconsistent under a 180-degree turn of the image, these
    are not)."""
    n = len(kps)
    pts = np.array([k.pt for k in kps], dtype=np.float64).reshape(n, 2)
    level = np.array([k.octave for k in kps], dtype=np.int64)
    h, w = shape
    for L in np.unique(level[level > 0]):
        s = level == L
        scale = float(factor) ** int(L)
        pts[s] = _full_resolution(np.rint(pts[s] / scale), max(1, round(w / scale)) / w, max(1, round(h / scale)) / h)
    return pts


def _unique_rows(x: np.ndarray, order: np.ndarray) -> np.ndarray:
    """Indices (into ``order``) of the first occurrence of every point of x[order], to 1e-3 px."""
    _, first = np.unique(np.round(x[order] * 1000.0).astype(np.int64), axis=0, return_index=True)
    return np.sort(first)


def _downscaled(img: np.ndarray, max_size):
    """(image, sx, sy): img shrunk (area averaging) so that its longer side is at most max_size
    pixels, and the scale of each axis (new size / old size); (img, 1, 1) when it already fits."""
    import cv2

    h, w = img.shape
    if max_size is None or max(h, w) <= max_size:
        return img, 1.0, 1.0
    s = max_size / max(h, w)
    nw, nh = max(8, int(round(w * s))), max(8, int(round(h * s)))
    return cv2.resize(img, (nw, nh), interpolation=cv2.INTER_AREA), nw / w, nh / h


def _full_resolution(pts: np.ndarray, sx: float, sy: float) -> np.ndarray:
    """Keypoints of a downscaled image in the pixels of the original: pixel i of the small image
    spans [i / s, (i + 1) / s) of the original's pixel edges, so its centre, i, is at (i + 0.5) / s -
    0.5 in coordinates with the centre of the top-left pixel at 0."""
    if sx == 1.0 and sy == 1.0:
        return pts
    return (pts + 0.5) / np.array([sx, sy]) - 0.5


def match(image1, image2, *, detector: str = "sift", ratio: float = 0.8, max_features: int = 8000,
          cross_check: bool = True, max_size: int | None = None) -> Matches:
    """Match two images: features, nearest neighbours by brute force, Lowe's ratio test, mutual check.

    Args:
        image1, image2: paths or arrays (see :func:`load_gray`); colour is converted to grey.
        detector: "sift" (OpenCV's SIFT, float descriptors compared in L2; the default) or "orb"
            (binary descriptors compared by Hamming distance; faster, fewer and less accurate
            matches).
        ratio: a match i -> j is kept when the nearest descriptor j of image 2 is closer than
            ``ratio`` times the second nearest (Lowe 2004), in (0, 1].
        max_features: at most this many features per image (the strongest by detector response).
        cross_check: also require mutual nearest neighbours (i is the nearest descriptor of image 1
            to j as well).
        max_size: None (the default: full resolution) or an integer >= 64: an image whose longer side
            exceeds it is shrunk to that size (area averaging) before the features are detected, as
            COLMAP's ``max_image_size`` (3200) does; the matches are returned in the original image's
            pixels all the same. Measured on rendered 3000 x 3000 photos
            (``benchmarks/results/match_size.md``, medians of 4 scenes): ``max_size=2000`` takes 0.55x
            the time and half the memory of full resolution (2.2 -> 1.1 GB for the pair), the matches'
            error grows 0.067 -> 0.078 px and F's 0.11 -> 0.16 px (Zhang); 1024: 0.4x the time, 0.4 GB,
            F 0.40 px.

    Returns:
        :class:`Matches` (x1, x2, ratio), ordered by the features of image 1. Matches are one to one
        in pixel positions too: of several matches from the same position (SIFT gives one feature per
        orientation), or to the same position, only the one with the smallest ratio is kept (the
        first on ties). N may be 0 when an image has fewer than two features.

    The result is deterministic for the same input (brute-force matching, no random trees).
    """
    import cv2

    detector = check_choice(detector, "detector", DETECTORS)
    if isinstance(ratio, bool) or not isinstance(ratio, numbers.Real):
        raise TypeError(f"ratio: expected a number in (0, 1], got {type(ratio).__name__}")
    ratio = float(ratio)
    if not 0.0 < ratio <= 1.0:
        raise ValueError(f"ratio: expected a number in (0, 1], got {plain(ratio)!r}")
    max_features = check_int(max_features, "max_features", 2)
    if not isinstance(cross_check, (bool, np.bool_)):
        raise TypeError(f"cross_check: expected a bool, got {type(cross_check).__name__}")
    if max_size is not None:
        max_size = check_int(max_size, "max_size", 64)
    img1, img2 = load_gray(image1, "image1"), load_gray(image2, "image2")

    small1, sx1, sy1 = _downscaled(img1, max_size)
    small2, sx2, sy2 = _downscaled(img2, max_size)
    p1, d1, norm = _features(small1, detector, max_features)
    p2, d2, _ = _features(small2, detector, max_features)
    p1, p2 = _full_resolution(p1, sx1, sy1), _full_resolution(p2, sx2, sy2)
    empty = Matches(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))
    if d1 is None or d2 is None or len(p1) < 2 or len(p2) < 2:
        return empty
    bf = cv2.BFMatcher(norm)
    knn = bf.knnMatch(d1, d2, k=2)
    q, t, r = [], [], []
    for m in knn:
        if len(m) < 2:
            continue
        d_first, d_second = m[0].distance, m[1].distance
        rho = d_first / d_second if d_second > 0 else (0.0 if d_first == 0 else 1.0)
        if rho < ratio or (ratio == 1.0 and rho <= 1.0):
            q.append(m[0].queryIdx)
            t.append(m[0].trainIdx)
            r.append(rho)
    q, t, r = np.array(q, dtype=np.int64), np.array(t, dtype=np.int64), np.array(r, dtype=np.float64)
    if cross_check and len(q):
        back = np.array([m[0].trainIdx if m else -1 for m in bf.knnMatch(d2, d1, k=1)], dtype=np.int64)
        keep = back[t] == q
        q, t, r = q[keep], t[keep], r[keep]
    if not len(q):
        return empty
    x1, x2 = p1[q], p2[t]
    # one to one in positions: best ratio first (stable sort: the first on ties), then the original order
    order = np.argsort(r, kind="stable")
    order = order[_unique_rows(x1, order)]
    order = order[_unique_rows(x2, order)]
    order = np.sort(order)
    return Matches(x1[order], x2[order], r[order])
