"""Synthetic two-view scenes following the paper's simulation protocol (Sec. III-A).

The concrete protocol used by fhgraph's checks:

* camera 1 at distance 10 from the origin in a random direction, looking at the origin with its aim
  jittered by N(0, 0.5^2) per axis; camera 2 displaced from camera 1 by N(0, 3^2) per axis and also
  looking at the origin (``motion="general"``), or with camera 1's orientation and displaced along
  camera 1's x axis by 3 units (``motion="sideways"``: the epipole is at infinity);
* each plane a 4x4 square patch centred uniformly in [-2, 2]^3 whose normal is within 70 degrees of
  the directions to both camera centres, with ``points_per_plane`` points uniform on it;
* ``off_plane_points`` points uniform in [-3, 3]^3;
* every point at least 1 unit in front of both cameras (scenes are redrawn until this holds);
* one focal length for both cameras (principal point 0) such that all points fall in [-256, 256]^2;
* i.i.d. N(0, sigma^2) noise on both coordinates of every point in both images;
* with ``relief`` > 0, each plane's points are moved off their plane along its normal by N(0, d_k^2),
  d_k chosen so that the RMS Sampson distance (15) of the noise-free points to the plane's
  homography is ``relief`` pixels (the relief tau_k of :mod:`fhgraph.geometry.relief`); ``H`` stays
  the homography of the plane itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ._checks import as_rng
from .geometry import fundamental_from_cameras, homography_from_plane, project, sampson_H

__all__ = ["Scene", "SequenceScene", "displace_relief", "simulate", "simulate_sequence"]


@dataclass
class Scene:
    """A synthetic two-view scene.

    x1, x2: (N, 2) noisy pixel coordinates; x1_true, x2_true: (N, 2) noise-free ones; labels: (N,)
    plane id per point (-1 = on no plane); F: (3, 3) true F (x2^T F x1 = 0, unit norm); H: dict plane
    id -> (3, 3) true H; P1, P2: (3, 4) cameras; X: (N, 3) world points; planes: dict plane id ->
    (4,) plane pi (pi^T [X; 1] = 0); sigma: noise standard deviation in pixels; image_size: (W, H)
    of the [-256, 256]^2 image window.
    """

    x1: np.ndarray
    x2: np.ndarray
    x1_true: np.ndarray
    x2_true: np.ndarray
    labels: np.ndarray
    F: np.ndarray
    H: dict
    P1: np.ndarray
    P2: np.ndarray
    X: np.ndarray
    planes: dict
    sigma: float
    image_size: tuple = field(default=(512, 512))

    def with_noise(self, sigma: float, rng=None) -> "Scene":
        """The same scene with fresh noise of standard deviation sigma (pixels)."""
        rng = as_rng(rng)
        x1 = self.x1_true + sigma * rng.standard_normal(self.x1_true.shape)
        x2 = self.x2_true + sigma * rng.standard_normal(self.x2_true.shape)
        return replace(self, x1=x1, x2=x2, sigma=float(sigma))


def _look_at(C: np.ndarray, target: np.ndarray) -> np.ndarray:
    z = target - C
    z = z / np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(up, z)
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    return np.vstack([x, y, z])


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.standard_normal(3)
    return v / np.linalg.norm(v)


def _depths(Rot: np.ndarray, C: np.ndarray, X: np.ndarray) -> np.ndarray:
    return (X - C) @ Rot[2]


def _draw_points(rng, centres, n_planes, points_per_plane, off_plane_points):
    """(X (N, 3), labels (N,), planes {k: pi}) of the protocol, or None when no plane normal within
    70 degrees of the directions to all camera ``centres`` was found."""
    cos70 = np.cos(np.deg2rad(70.0))
    pts, labs, planes = [], [], {}
    for k in range(n_planes):
        c = rng.uniform(-2.0, 2.0, 3)
        for _ in range(1000):
            n = _unit(rng)
            if all(abs(n @ (C - c)) / np.linalg.norm(C - c) >= cos70 for C in centres):
                break
        else:
            return None
        a = np.cross(n, _unit(rng))
        a /= np.linalg.norm(a)
        b = np.cross(n, a)
        st = rng.uniform(-2.0, 2.0, (points_per_plane, 2))
        pts.append(c + st[:, :1] * a + st[:, 1:] * b)
        labs.append(np.full(points_per_plane, k))
        planes[k] = np.append(n, -n @ c)
    pts.append(rng.uniform(-3.0, 3.0, (off_plane_points, 3)))
    labs.append(np.full(off_plane_points, -1))
    return np.vstack(pts), np.concatenate(labs).astype(int), planes


def displace_relief(X: np.ndarray, labels: np.ndarray, planes: dict, P1: np.ndarray, P2: np.ndarray, H: dict,
                    relief: float, rng) -> np.ndarray:
    """(N, 3) world points X with each plane's points moved along its normal by N(0, d_k^2), d_k such
    that the RMS Sampson distance (15) of their projections by P1, P2 to the plane's homography H[k]
    is ``relief`` pixels (the Sampson distance is linear in a small displacement: a small probe is
    scaled to the target, then once more for the slight nonlinearity)."""
    X = np.array(X, dtype=float)
    rng = as_rng(rng)
    for k, pi in planes.items():
        m = labels == k
        d = rng.standard_normal(int(m.sum()))
        n = pi[:3]

        def rms(scale):
            Y = X[m] + scale * d[:, None] * n
            return float(np.sqrt(np.mean(sampson_H(H[k], project(P1, Y), project(P2, Y)))))

        probe = 1e-4 * max(float(np.ptp(X[m], axis=0).max()), 1e-12)
        scale = probe * relief / rms(probe)
        scale *= relief / rms(scale)
        X[m] = X[m] + scale * d[:, None] * n
    return X


def simulate(
    n_planes: int = 1,
    *,
    sigma: float = 1.0,
    points_per_plane: int = 20,
    off_plane_points: int = 20,
    motion: str = "general",
    relief: float = 0.0,
    rng=None,
) -> Scene:
    """Draw a scene of ``n_planes`` planes (see the module docstring for the protocol).

    Args:
        n_planes: number of planes (>= 0).
        sigma: noise standard deviation in pixels, per coordinate, both images.
        points_per_plane: points on each plane.
        off_plane_points: points on no plane (uniform in [-3, 3]^3).
        motion: "general" or "sideways" (camera 2 translated along camera 1's x axis: epipole at
            infinity).
        relief: RMS distance, pixels, of each plane's noise-free matches from its homography (points
            displaced in depth along the plane normal; 0 = flat planes, the paper's protocol).
        rng: numpy Generator, seed or None.
    """
    if motion not in ("general", "sideways"):
        raise ValueError(f"motion: expected 'general' or 'sideways', got {motion!r}")
    for name, val in (("n_planes", n_planes), ("points_per_plane", points_per_plane),
                      ("off_plane_points", off_plane_points)):
        if not isinstance(val, (int, np.integer)) or val < 0:
            raise ValueError(f"{name}: expected a non-negative integer, got {val!r}")
    if not np.isfinite(sigma) or sigma < 0:
        raise ValueError(f"sigma: expected a finite non-negative number of pixels, got {sigma!r}")
    if n_planes * points_per_plane + off_plane_points == 0:
        raise ValueError(f"n_planes, points_per_plane, off_plane_points: the scene would have no points "
                         f"({n_planes} planes of {points_per_plane}, {off_plane_points} off them)")
    if isinstance(relief, bool) or not isinstance(relief, (int, float, np.integer, np.floating)) or \
            not np.isfinite(relief) or relief < 0:
        raise ValueError(f"relief: expected a finite non-negative number of pixels, got {relief!r}")
    rng = as_rng(rng)
    for _ in range(10_000):
        C1 = 10.0 * _unit(rng)
        R1 = _look_at(C1, 0.5 * rng.standard_normal(3))
        if motion == "general":
            C2 = C1 + 3.0 * rng.standard_normal(3)
            if np.linalg.norm(C2) < 4.0:
                continue
            R2 = _look_at(C2, np.zeros(3))
        else:
            C2 = C1 + 3.0 * R1[0]
            R2 = R1
        drawn = _draw_points(rng, [C1, C2], n_planes, points_per_plane, off_plane_points)
        if drawn is None:
            continue
        X, labels, planes = drawn
        if min(_depths(R1, C1, X).min(), _depths(R2, C2, X).min()) < 1.0:
            continue
        break
    else:  # pragma: no cover - the protocol practically never fails 10,000 times
        raise RuntimeError("simulate: could not draw a valid scene")
    P1 = R1 @ np.hstack([np.eye(3), -C1[:, None]])
    P2 = R2 @ np.hstack([np.eye(3), -C2[:, None]])
    u1, u2 = project(P1, X), project(P2, X)
    f = 256.0 / max(np.abs(u1).max(), np.abs(u2).max())
    K = np.diag([f, f, 1.0])
    P1, P2 = K @ P1, K @ P2
    x1t, x2t = project(P1, X), project(P2, X)
    F = fundamental_from_cameras(P1, P2)
    H = {k: homography_from_plane(P1, P2, pi) for k, pi in planes.items()}
    if relief > 0:
        X = displace_relief(X, labels, planes, P1, P2, H, relief, rng)
        x1t, x2t = project(P1, X), project(P2, X)
    return Scene(
        x1=x1t + sigma * rng.standard_normal(x1t.shape),
        x2=x2t + sigma * rng.standard_normal(x2t.shape),
        x1_true=x1t,
        x2_true=x2t,
        labels=labels,
        F=F,
        H=H,
        P1=P1,
        P2=P2,
        X=X,
        planes=planes,
        sigma=float(sigma),
    )


@dataclass
class SequenceScene:
    """A synthetic multi-view sequence: every point seen in every view.

    x: (V, N, 2) noisy pixels; x_true: (V, N, 2); labels: (N,) global plane ids (-1 none); P: V
    cameras (3, 4); X: (N, 3); planes: dict id -> (4,); sigma: pixels. ``F(i, j)`` and ``H(i, j, k)``
    give the true matrices of a pair.
    """

    x: np.ndarray
    x_true: np.ndarray
    labels: np.ndarray
    P: list
    X: np.ndarray
    planes: dict
    sigma: float

    def F(self, i: int, j: int) -> np.ndarray:
        return fundamental_from_cameras(self.P[i], self.P[j])

    def H(self, i: int, j: int, k: int) -> np.ndarray:
        return homography_from_plane(self.P[i], self.P[j], self.planes[k])

    def with_noise(self, sigma: float, rng=None) -> "SequenceScene":
        rng = as_rng(rng)
        return replace(self, x=self.x_true + sigma * rng.standard_normal(self.x_true.shape), sigma=float(sigma))


def simulate_sequence(n_views: int = 4, n_planes: int = 2, *, sigma: float = 1.0, points_per_plane: int = 20,
                      off_plane_points: int = 20, step_degrees: float = 10.0, rng=None) -> SequenceScene:
    """Views on an arc around the scene (radius 10, ``step_degrees`` apart, elevation jittered),
    all looking at the origin; planes and points as in :func:`simulate` (normals within 70 degrees
    of every view's direction); one focal length putting all points in [-256, 256]^2."""
    if not isinstance(n_views, (int, np.integer)) or n_views < 2:
        raise ValueError(f"n_views: expected an integer >= 2, got {n_views!r}")
    rng = as_rng(rng)
    for _ in range(10_000):
        az0, el = rng.uniform(0, 2 * np.pi), rng.uniform(-0.3, 0.3)
        Cs = []
        for v in range(n_views):
            az = az0 + np.deg2rad(step_degrees) * v
            e = el + 0.05 * rng.standard_normal()
            Cs.append(10.0 * np.array([np.cos(az) * np.cos(e), np.sin(az) * np.cos(e), np.sin(e)]))
        Rs = [_look_at(C, 0.3 * rng.standard_normal(3)) for C in Cs]
        drawn = _draw_points(rng, Cs, n_planes, points_per_plane, off_plane_points)
        if drawn is None:
            continue
        X, labels, planes = drawn
        if min(_depths(R, C, X).min() for R, C in zip(Rs, Cs)) < 1.0:
            continue
        break
    else:  # pragma: no cover
        raise RuntimeError("simulate_sequence: could not draw a valid scene")
    Ps = [R @ np.hstack([np.eye(3), -C[:, None]]) for R, C in zip(Rs, Cs)]
    f = 256.0 / max(np.abs(project(P, X)).max() for P in Ps)
    K = np.diag([f, f, 1.0])
    Ps = [K @ P for P in Ps]
    xt = np.stack([project(P, X) for P in Ps])
    return SequenceScene(x=xt + sigma * rng.standard_normal(xt.shape), x_true=xt,
                         labels=labels, P=Ps, X=X, planes=planes, sigma=float(sigma))
