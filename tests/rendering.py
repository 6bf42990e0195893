"""Photos for the tests: random textures on planes, rendered by pinhole cameras with cv2.warpPerspective.

The ground truth (F from the cameras, each plane's homography from view 1 to view 2, the plane each
pixel shows) is exact, so the matcher and the estimate from images can be checked on pairs that no
parameter was tuned on.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from fhgraph.geometry import fundamental_from_cameras

SIZE = 512


def texture(rng, size: int = SIZE) -> np.ndarray:
    """(size, size) uint8: random noise over scales 3..48 px, histogram-equalized, with random
    filled circles and rectangles on it (blobs and corners for SIFT)."""
    img = np.zeros((size, size))
    for cell in (3, 6, 12, 24, 48):
        n = size // cell + 1
        img += cv2.resize(rng.standard_normal((n, n)), (size, size), interpolation=cv2.INTER_CUBIC)
    img = (img - img.min()) / (img.max() - img.min())
    img = cv2.equalizeHist(np.round(255 * img).astype(np.uint8))
    for _ in range(150):
        c = tuple(int(v) for v in rng.integers(0, size, 2))
        grey = int(rng.integers(0, 256))
        r = int(rng.integers(3, 14))
        if rng.random() < 0.5:
            cv2.circle(img, c, r, grey, -1, lineType=cv2.LINE_AA)
        else:
            cv2.rectangle(img, (c[0] - r, c[1] - r), (c[0] + r, c[1] + int(rng.integers(3, 14))), grey, -1)
    return img


def camera(K, R, C) -> np.ndarray:
    """P = K [R | -R C]."""
    return K @ np.hstack([R, -R @ np.reshape(C, (3, 1))])


def rotation(rx: float, ry: float, rz: float) -> np.ndarray:
    return cv2.Rodrigues(np.array([rx, ry, rz], dtype=float))[0]


@dataclass
class Scene:
    images: tuple          # (image 1, image 2), (SIZE, SIZE) uint8
    F: np.ndarray          # x2^T F x1 = 0
    H: list                # per plane, view 1 -> view 2
    plane_map: np.ndarray  # (SIZE, SIZE) int: the plane each pixel of view 1 shows, -1 none
    P: tuple


def render_planes(rng, planes, P1, P2, size: int = SIZE) -> Scene:
    """Render textured rectangles; planes: list of (origin, a, b) in world units, the rectangle
    origin + u a + v b for u, v in [0, 1] (it carries a random size x size texture). The rectangles
    must not occlude each other (a concave corner seen from inside, say)."""
    textures = [texture(rng, size) for _ in planes]
    images, maps = [], []
    Hs = []
    for P in (P1, P2):
        img = np.zeros((size, size), np.uint8)
        owner = -np.ones((size, size), int)
        Ht = []
        for k, (o, a, b) in enumerate(planes):
            T = np.column_stack([np.append(a, 0) / size, np.append(b, 0) / size, np.append(o, 1)])  # tex px -> X
            Hk = P @ T
            Ht.append(Hk)
            tex = textures[k]
            warped = cv2.warpPerspective(tex, Hk, (size, size), flags=cv2.INTER_LINEAR)
            mask = cv2.warpPerspective(np.ones((size, size), np.uint8), Hk, (size, size), flags=cv2.INTER_NEAREST)
            img[mask > 0] = warped[mask > 0]
            owner[mask > 0] = k
        images.append(img)
        maps.append(owner)
        Hs.append(Ht)
    H = [Hs[1][k] @ np.linalg.inv(Hs[0][k]) for k in range(len(planes))]
    H = [h / np.linalg.norm(h) for h in H]
    return Scene(tuple(images), fundamental_from_cameras(P1, P2), H, maps[0], (P1, P2))


def corner_scene(rng, *, baseline=(0.6, 0.1, 0.2), turn=(0.02, -0.08, 0.01)) -> Scene:
    """Two walls meeting in a vertical fold 8 units ahead, seen from inside the corner by two cameras
    (f = 500 px, 512 x 512); camera 2 moved by ``baseline`` and turned by ``turn`` (radians)."""
    K = np.array([[500.0, 0, SIZE / 2], [0, 500.0, SIZE / 2], [0, 0, 1]])
    P1 = camera(K, np.eye(3), np.zeros(3))
    P2 = camera(K, rotation(*turn), np.asarray(baseline, float))
    fold = np.array([0.0, -6.0, 8.0])
    left = np.array([-1.0, 0.0, -0.7]) * 9.0
    right = np.array([1.0, 0.0, -0.7]) * 9.0
    up = np.array([0.0, 12.0, 0.0])
    return render_planes(rng, [(fold, left, up), (fold, right, up)], P1, P2)
