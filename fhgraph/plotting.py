"""Pictures of estimates: matches on two photos coloured by plane; the epipole's confidence ellipse, epipolar bands.

The numerical helpers (:func:`confidence_ellipse`, :func:`line_covariance`, :func:`line_offset_std`,
:func:`epipolar_band`) are pure numpy. Only :func:`plot_epipole_uncertainty` needs matplotlib, which
is imported when it is called (the optional extra ``pip install fhgraph[plot]``), as for
:func:`plot_matches` (two photos side by side, matches coloured by plane, epipolar lines, epipoles).

Uncertainty model (Hartley & Zisserman 2nd ed., Sec. 5.2 and 11.4, first-order propagation):

* the epipolar line of x1 is l = F x1; with vec(F) row-major, l = (I3 kron x1^T) vec(F), so its
  covariance is Cov_l = J Cov_F J^T with J = I3 kron [x1; 1]^T (3 x 9);
* the signed distance of a pixel point p to l is d(p) = l^T p~ / |(l1, l2)| with p~ = [p; 1]; its
  gradient is dd/dl = p~ / n - (l^T p~) (l1, l2, 0) / n^3, n = |(l1, l2)|, so
  Var d(p) = (dd/dl)^T Cov_l (dd/dl). For p on the estimated line this is how far (perpendicular to
  itself) the line moves at p: the band is p +- sqrt(chi2_1(level)) sqrt(Var d(p)) along the line's
  normal;
* the epipole's pixel position has the covariance ``result.covariance_e2()``; its ``level`` region is
  the ellipse (e - mean)^T Cov^-1 (e - mean) = chi2_2(level) (HZ eq. 5.9 and Sec. 5.2.3).

Covariances are first order (the Cramer-Rao / KCR bound of the Sampson model at the estimate, see
:mod:`fhgraph.uncertainty`), in pixels.
"""

from __future__ import annotations

import math

import numpy as np

from ._checks import as_rng, check_pair, check_points, check_probability
from .detection.thresholds import chi2_quantile
from .geometry import left_null_vector

__all__ = ["chi2_quantile", "confidence_ellipse", "line_covariance", "line_offset_std", "epipolar_band",
           "plot_epipole_uncertainty", "plot_matches", "save_matches_picture", "plane_style", "PLANE_COLOURS", "PLANE_MARKERS"]

# The view is widened to show the epipole (and its ellipse) only while it stays within this many
# image widths/heights; otherwise the epipole is annotated at the border of the image window.
_MAX_VIEW_FACTOR = 4.0

# gid of each kind of artist plot_epipole_uncertainty adds (for tests and post-processing)
GID_POINTS = "fhgraph-points-x2"
GID_CHOSEN = "fhgraph-chosen-x2"
GID_LINE = "fhgraph-epipolar-line"
GID_BAND = "fhgraph-epipolar-band"
GID_EPIPOLE = "fhgraph-epipole"
GID_ELLIPSE = "fhgraph-epipole-ellipse"
GID_ANNOTATION = "fhgraph-epipole-annotation"
GID_IMAGE = "fhgraph-image-window"


def _check_cov2(cov, name: str) -> np.ndarray:
    try:
        C = np.asarray(cov, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected a (2, 2) numeric matrix, got {type(cov).__name__}") from None
    if C.shape != (2, 2) or not np.all(np.isfinite(C)):
        raise ValueError(f"{name}: expected a finite (2, 2) matrix, got shape {C.shape}")
    scale = max(np.abs(C).max(), np.finfo(float).tiny)
    if not np.allclose(C, C.T, rtol=0, atol=1e-9 * scale):
        raise ValueError(f"{name}: expected a symmetric matrix, got {C.tolist()}")
    C = 0.5 * (C + C.T)
    if np.linalg.eigvalsh(C).min() < -1e-12 * scale:
        raise ValueError(f"{name}: expected a positive semi-definite matrix, got eigenvalues "
                         f"{np.linalg.eigvalsh(C).tolist()}")
    return C


def confidence_ellipse(mean, cov, level: float = 0.95, n_points: int = 100) -> np.ndarray:
    """Boundary of the ``level`` confidence region of a 2-D Gaussian.

    Args:
        mean: (2,) centre, e.g. the epipole in pixels.
        cov: (2, 2) symmetric positive semi-definite covariance (pixels squared).
        level: probability mass inside the ellipse, in (0, 1).
        n_points: number of boundary points (>= 3).

    Returns:
        (n_points, 2) points p with (p - mean)^T cov^-1 (p - mean) = chi2_2(level), evenly spaced in
        the angle of the whitened frame, without repeating the first point (close it when drawing).
    """
    m = np.asarray(mean, dtype=float)
    if m.shape != (2,) or not np.all(np.isfinite(m)):
        raise ValueError(f"mean: expected a finite (2,) point, got shape {m.shape}")
    C = _check_cov2(cov, "cov")
    if isinstance(n_points, bool) or not isinstance(n_points, (int, np.integer)) or n_points < 3:
        raise ValueError(f"n_points: expected an integer >= 3, got {n_points!r}")
    q = chi2_quantile(level, 2)
    w, V = np.linalg.eigh(C)
    t = np.linspace(0.0, 2.0 * np.pi, int(n_points), endpoint=False)
    circle = np.vstack([np.cos(t), np.sin(t)])
    return m + ((V * np.sqrt(np.clip(w, 0.0, None) * q)) @ circle).T


def line_covariance(F, cov_F, x1) -> np.ndarray:
    """Covariance of the epipolar lines l = F x1 in view 2.

    Args:
        F: (3, 3), x2^T F x1 = 0 in pixels.
        cov_F: (9, 9) covariance of vec(F), row-major (as ``result.covariance_F()``).
        x1: (M, 2) pixel points of view 1.

    Returns:
        (M, 3, 3): (I3 kron x~^T) cov_F (I3 kron x~^T)^T with x~ = [x1; 1], in the units of l = F x~.
    """
    F = np.asarray(F, dtype=float)
    C = np.asarray(cov_F, dtype=float)
    if F.shape != (3, 3):
        raise ValueError(f"F: expected shape (3, 3), got {F.shape}")
    if C.shape != (9, 9):
        raise ValueError(f"cov_F: expected shape (9, 9), got {C.shape}")
    x = check_points(x1, "x1")
    X = np.column_stack([x, np.ones(len(x))])
    J = np.einsum("ab,mc->mabc", np.eye(3), X).reshape(len(x), 3, 9)  # d l / d vec(F) = I3 kron x~^T
    Cl = np.einsum("mai,ij,mbj->mab", J, C, J)
    return 0.5 * (Cl + np.swapaxes(Cl, 1, 2))


def line_offset_std(l, cov_l, p) -> np.ndarray:
    """Standard deviation (pixels) of the signed distance of fixed points p to an uncertain line.

    Args:
        l: (3,) line, l^T [x; 1] = 0 in pixels (any scale).
        cov_l: (3, 3) covariance of l (in the scale of ``l``).
        p: (S, 2) pixel points.

    Returns:
        (S,) sqrt(g^T cov_l g) with g = d d(p) / d l = p~ / n - (l^T p~) (l1, l2, 0) / n^3,
        n = |(l1, l2)|: first-order propagation through d(p) = l^T p~ / n.
    """
    l = np.asarray(l, dtype=float)
    Cl = np.asarray(cov_l, dtype=float)
    if l.shape != (3,) or not np.all(np.isfinite(l)):
        raise ValueError(f"l: expected a finite (3,) line, got shape {l.shape}")
    if Cl.shape != (3, 3):
        raise ValueError(f"cov_l: expected shape (3, 3), got {Cl.shape}")
    n = math.hypot(l[0], l[1])
    if n == 0.0:
        raise ValueError("l: the line at infinity (l1 = l2 = 0) has no distance to image points")
    P = np.column_stack([check_points(p, "p"), np.ones(len(p))])
    g = P / n - np.outer(P @ l, np.array([l[0], l[1], 0.0])) / n ** 3
    return np.sqrt(np.clip(np.einsum("sa,ab,sb->s", g, Cl, g), 0.0, None))


def _clip_line(l: np.ndarray, box) -> tuple[np.ndarray, np.ndarray] | None:
    """End points of the part of line l inside box (xmin, xmax, ymin, ymax), or None (Liang-Barsky)."""
    xmin, xmax, ymin, ymax = box
    n = math.hypot(l[0], l[1])
    if n == 0.0:
        return None
    c = np.array([0.5 * (xmin + xmax), 0.5 * (ymin + ymax)])
    nrm = l[:2] / n
    p0 = c - (l[:2] @ c + l[2]) / n * nrm  # foot of the perpendicular from the box centre
    d = np.array([-nrm[1], nrm[0]])
    lo, hi = -np.inf, np.inf
    for k, (a, b) in enumerate(((xmin, xmax), (ymin, ymax))):
        if abs(d[k]) < 1e-15:
            if not (a <= p0[k] <= b):
                return None
            continue
        t1, t2 = sorted(((a - p0[k]) / d[k], (b - p0[k]) / d[k]))
        lo, hi = max(lo, t1), min(hi, t2)
    if not hi > lo:
        return None
    return p0 + lo * d, p0 + hi * d


def epipolar_band(F, cov_F, x1, box, *, level: float = 0.95, n_samples: int = 50):
    """The epipolar line of one point x1 inside a box of view 2, with its ``level`` uncertainty band.

    Args:
        F: (3, 3), x2^T F x1 = 0 in pixels; cov_F: (9, 9) covariance of vec(F) (row-major).
        x1: (2,) pixel point of view 1.
        box: (xmin, xmax, ymin, ymax) pixels of view 2.
        level: probability of the band at each point (1 dof: half-width sqrt(chi2_1(level)) std).
        n_samples: points sampled along the visible segment (>= 2).

    Returns:
        None if the line misses the box, else (points, normal, halfwidth): (S, 2) points on the line
        l = F x1 (pixels, evenly spaced between where it enters and leaves the box), (2,) unit normal
        (l1, l2) / n, and (S,) band half-width in pixels along that normal: the band is
        points +- halfwidth[:, None] * normal.
    """
    x = check_points(np.reshape(np.asarray(x1, dtype=float), (1, 2)), "x1")
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 2:
        raise ValueError(f"n_samples: expected an integer >= 2, got {n_samples!r}")
    k = math.sqrt(chi2_quantile(level, 1))
    F = np.asarray(F, dtype=float)
    l = F @ np.append(x[0], 1.0)
    seg = _clip_line(l, box)
    if seg is None:
        return None
    t = np.linspace(0.0, 1.0, int(n_samples))[:, None]
    pts = (1 - t) * seg[0] + t * seg[1]
    Cl = line_covariance(F, cov_F, x)[0]
    normal = l[:2] / math.hypot(l[0], l[1])
    return pts, normal, k * line_offset_std(l, Cl, pts)


def _pyplot():
    try:
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise ImportError("fhgraph.plotting needs matplotlib, an optional extra: pip install fhgraph[plot]") from exc
    return plt


def _box_union(a, b):
    return (min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3]))


def _box_fits(view, image) -> bool:
    w, h = image[1] - image[0], image[3] - image[2]
    return view[1] - view[0] <= _MAX_VIEW_FACTOR * w and view[3] - view[2] <= _MAX_VIEW_FACTOR * h


def _pad(box, frac: float = 0.05):
    w, h = box[1] - box[0], box[3] - box[2]
    s = max(w, h, 1.0) * frac
    return (box[0] - s, box[1] + s, box[2] - s, box[3] + s)


def _border_point(view, direction: np.ndarray, inset: float = 0.08) -> np.ndarray:
    """Where the ray from the view centre along ``direction`` leaves the view shrunk by ``inset``."""
    c = np.array([0.5 * (view[0] + view[1]), 0.5 * (view[2] + view[3])])
    half = (1 - inset) * 0.5 * np.array([view[1] - view[0], view[3] - view[2]])
    d = direction / np.linalg.norm(direction)
    t = min(half[i] / abs(d[i]) for i in range(2) if abs(d[i]) > 1e-12)
    return c + t * d


def plot_epipole_uncertainty(result, x1, x2, *, ax=None, level: float = 0.95, n_lines: int = 8,
                             image_size=None, image_origin=(0, 0), rng=None):
    """Draw in view 2 the epipole with its confidence ellipse and epipolar lines with uncertainty bands.

    Args:
        result: a :class:`fhgraph.TwoViewResult` of method "joint" or "separate" (it needs covariances).
        x1, x2: (N, 2) pixel coordinates in views 1 and 2 (the matches that were estimated from).
        ax: matplotlib Axes to draw into; a new figure when None.
        level: confidence level of the ellipse (chi-square, 2 dof, of ``result.covariance_e2()``) and
            of the bands (1 dof: half-width sqrt(chi2_1(level)) times the std of the line's
            perpendicular position, see :func:`epipolar_band`).
        n_lines: number of epipolar lines l = F x1, for points x1 drawn at random without
            replacement (their matches x2 are marked in the same colour; the line should pass
            near them).
        image_size: (W, H) of view 2 in pixels; the image window is
            [x0, x0 + W] x [y0, y0 + H] with (x0, y0) = ``image_origin`` (for
            :func:`fhgraph.simulate.simulate` scenes: image_origin=(-256, -256), image_size=(512, 512)).
            None: the bounding box of x2.
        image_origin: (2,) pixel position of the image window's corner of smallest x and y.
        rng: numpy Generator, seed or None: which points get a line.

    Returns:
        The matplotlib Axes. y points down (image convention), aspect equal. The view is the image
        window, widened to show the epipole and its ellipse when that keeps it within
        4 image sizes. An epipole outside the view is annotated at the border, in its direction;
        one so far that its pixel covariance is meaningless (``covariance_e2`` raises ValueError) is
        annotated with its direction and the angular std from ``covariance_e2(homogeneous=True)``.
        Every data artist (not the legend) has a gid, one of the ``GID_*`` constants of this module.
    """
    x1, x2 = check_pair(x1, x2)
    level = check_probability(level, "level")
    if isinstance(n_lines, bool) or not isinstance(n_lines, (int, np.integer)) or n_lines < 0:
        raise ValueError(f"n_lines: expected a non-negative integer, got {n_lines!r}")
    origin = np.asarray(image_origin, dtype=float)
    if origin.shape != (2,) or not np.all(np.isfinite(origin)):
        raise ValueError(f"image_origin: expected a finite (2,) pixel position, got {image_origin!r}")
    if image_size is not None:
        size = np.asarray(image_size, dtype=float)
        if size.shape != (2,) or not np.all(np.isfinite(size)) or np.any(size <= 0):
            raise ValueError(f"image_size: expected (W, H) positive pixels, got {image_size!r}")
        image = (origin[0], origin[0] + size[0], origin[1], origin[1] + size[1])
    else:
        lo, hi = x2.min(axis=0), x2.max(axis=0)
        image = (lo[0], max(hi[0], lo[0] + 1.0), lo[1], max(hi[1], lo[1] + 1.0))
    rng = as_rng(rng)

    cov_F = result.covariance_F()  # raises ValueError for estimates without covariance
    F = np.asarray(result.F, dtype=float)
    e = np.asarray(result.e2, dtype=float)
    try:
        cov_e = result.covariance_e2()
        far = False
    except ValueError:
        cov_e = result.covariance_e2(homogeneous=True)
        far = True

    view = _pad(image, 0.02)
    ellipse = None
    if not far:
        pe = e[:2] / e[2]
        ellipse = confidence_ellipse(pe, cov_e, level)
        ell_box = _pad((ellipse[:, 0].min(), ellipse[:, 0].max(), ellipse[:, 1].min(), ellipse[:, 1].max()))
        pt_box = _pad((pe[0], pe[0], pe[1], pe[1]), 0.0)
        for extra in (ell_box, pt_box):
            cand = _pad(_box_union(image, extra), 0.03)
            if _box_fits(cand, image):
                view = cand
                break

    plt = _pyplot()
    from matplotlib.patches import Polygon, Rectangle

    if ax is None:
        _, ax = plt.subplots(figsize=(6, 6))
    ax.scatter(x2[:, 0], x2[:, 1], s=6, c="0.55", label="x2", zorder=2, gid=GID_POINTS)
    if image_size is not None:
        ax.add_patch(Rectangle((image[0], image[2]), image[1] - image[0], image[3] - image[2], fill=False,
                               ls="--", lw=0.8, ec="0.3", gid=GID_IMAGE, label="image"))

    n = min(int(n_lines), len(x1))
    chosen = np.sort(rng.choice(len(x1), size=n, replace=False)) if n else np.zeros(0, int)
    colours = plt.get_cmap("tab10")
    band_label = f"{level:.0%} band of F x1"
    for i, idx in enumerate(chosen):
        col = colours(i % 10)
        band = epipolar_band(F, cov_F, x1[idx], view, level=level)
        if band is None:
            continue
        pts, nrm, hw = band
        ax.plot(pts[:, 0], pts[:, 1], color=col, lw=1.0, zorder=3, gid=GID_LINE,
                label="epipolar line F x1" if i == 0 else None)
        poly = np.vstack([pts + hw[:, None] * nrm, (pts - hw[:, None] * nrm)[::-1]])
        ax.add_patch(Polygon(poly, closed=True, fc=col, ec="none", alpha=0.25, zorder=1, gid=GID_BAND,
                             label=band_label if i == 0 else None))
        ax.scatter([x2[idx, 0]], [x2[idx, 1]], s=30, color=col, edgecolors="k", linewidths=0.5, zorder=4,
                   gid=GID_CHOSEN)

    centre = np.array([0.5 * (view[0] + view[1]), 0.5 * (view[2] + view[3])])
    ann = dict(fontsize="small", ha="center", va="center", gid=GID_ANNOTATION, zorder=6,
               bbox=dict(boxstyle="round", fc="w", ec="0.5", alpha=0.85),
               arrowprops=dict(arrowstyle="->", color="k"))
    if not far:
        ax.add_patch(Polygon(ellipse, closed=True, fill=False, ec="crimson", lw=1.5, zorder=5, gid=GID_ELLIPSE,
                             label=f"{level:.0%} ellipse of e2"))
        semi = np.sqrt(np.clip(np.linalg.eigvalsh(cov_e), 0, None) * chi2_quantile(level, 2))
        inside = view[0] <= pe[0] <= view[1] and view[2] <= pe[1] <= view[3]
        if inside:
            ax.plot([pe[0]], [pe[1]], marker="x", ms=9, mew=2, color="crimson", ls="none", zorder=6,
                    gid=GID_EPIPOLE, label="epipole e2")
        else:
            tip = _border_point(view, pe - centre, inset=0.02)
            ax.annotate(f"e2 at ({pe[0]:.0f}, {pe[1]:.0f}) px, outside the view\n"
                        f"{level:.0%} ellipse semi-axes {semi[1]:.3g}, {semi[0]:.3g} px",
                        xy=tip, xytext=centre + 0.3 * (tip - centre), **ann)
    else:
        sgn = 1.0 if e[2] >= 0 else -1.0
        direction = sgn * (e[:2] - e[2] * centre)
        if not np.any(direction):
            direction = np.array([1.0, 0.0])
        tip = _border_point(view, direction, inset=0.02)
        ang = math.degrees(math.sqrt(max(np.linalg.eigvalsh(cov_e).max(), 0.0)))
        where = "at infinity" if abs(e[2]) < 1e-12 else f"at ({e[0] / e[2]:.3g}, {e[1] / e[2]:.3g}) px"
        ax.annotate(f"e2 far away ({where})\ndirection ({direction[0] / np.linalg.norm(direction):.3f}, "
                    f"{direction[1] / np.linalg.norm(direction):.3f}), angular std {ang:.2g} deg",
                    xy=tip, xytext=centre + 0.3 * (tip - centre), **ann)

    ax.set_xlim(view[0], view[1])
    ax.set_ylim(view[3], view[2])  # image convention: y down
    ax.set_aspect("equal")
    ax.set_xlabel("x [px] (view 2)")
    ax.set_ylabel("y [px] (view 2)")
    ax.legend(fontsize="x-small", loc="best", framealpha=0.8)
    return ax


# ---------------------------------------------------------------------------------- matches on photos

#: Kelly's colours of maximum contrast (without white, black and grey, which mark outliers and
#: points on no plane): 19 qualitative colours; plane i gets colour i % 19 and marker i // 19 % 4.
PLANE_COLOURS = ("#0067A5", "#F38400", "#008856", "#BE0032", "#875692", "#F3C300", "#A1CAF1", "#E68FAC",
                 "#882D17", "#8DB600", "#604E97", "#F99379", "#2B3D26", "#DCD300", "#B3446C", "#C2B280",
                 "#654522", "#E25822", "#F6A600")
PLANE_MARKERS = ("o", "s", "^", "D")

GID_PLANE = "fhgraph-plane-points"
GID_MATCH_LINE = "fhgraph-match-line"
GID_OFF_PLANE = "fhgraph-off-plane-points"
GID_OUTLIER = "fhgraph-outliers"
GID_EPIPOLE1 = "fhgraph-epipole-view1"


def plane_style(i: int) -> tuple[str, str]:
    """(colour, marker) of the i-th plane (0, 1, ...): distinct for 4 x 19 = 76 planes."""
    i = int(i)
    return PLANE_COLOURS[i % len(PLANE_COLOURS)], PLANE_MARKERS[(i // len(PLANE_COLOURS)) % len(PLANE_MARKERS)]


def _outlined(width: float = 2.0):
    from matplotlib import patheffects

    return [patheffects.withStroke(linewidth=width, foreground="black")]


def plot_matches(result, x1, x2, image1, image2, *, ax=None, n_lines: int = 6, level: float = 0.95,
                 rng=None, title: str | None = None):
    """Draw two photos side by side with the matches coloured by plane, epipolar lines and the epipole.

    Args:
        result: a :class:`fhgraph.TwoViewResult` estimated from ``x1, x2`` (its labels and inliers).
        x1, x2: (N, 2) pixel coordinates in images 1 and 2 (as :func:`fhgraph.match` gives them).
        image1, image2: paths or arrays (see :func:`fhgraph.matching.load_gray`); shown in grey.
        ax: matplotlib Axes; a new figure when None.
        n_lines: epipolar line pairs to draw (F^T x2 in image 1, F x1 in image 2) for matches on planes
            (or inliers, when there are no planes), drawn at random without replacement.
        level: probability of the epipole's confidence ellipse (chi-square, 2 dof, of
            ``result.covariance_e2()``; drawn when that succeeds and the epipole is in image 2).
        rng: numpy Generator, seed or None (seed 0): which matches get epipolar lines.
        title: the Axes title; default a one-line count of matches, inliers, planes and outliers.

    Returns:
        The matplotlib Axes: image 1 at x in [0, W1), image 2 shifted right by W1 (pixel centres at
        integer coordinates, y down). Planes are in :data:`PLANE_COLOURS` (a line joins each plane
        match), inliers on no plane are white circles with a black edge, outliers black crosses with a
        white edge (visible on dark and light images). The legend has one entry per plane (with its
        point count), one for inliers on no plane, one for outliers, and one each for the epipolar
        lines and the epipole when they are drawn. Data artists carry the ``GID_*`` gids.
    """
    from .matching import load_gray

    x1, x2 = check_pair(x1, x2)
    level = check_probability(level, "level")
    if isinstance(n_lines, bool) or not isinstance(n_lines, (int, np.integer)) or n_lines < 0:
        raise ValueError(f"n_lines: expected a non-negative integer, got {n_lines!r}")
    labels = np.asarray(result.labels)
    inliers = np.asarray(result.inliers, dtype=bool)
    if len(labels) != len(x1):
        raise ValueError(f"result: estimated from {len(labels)} matches, but x1 and x2 have {len(x1)}")
    img1, img2 = load_gray(image1, "image1"), load_gray(image2, "image2")
    (h1, w1), (h2, w2) = img1.shape, img2.shape
    canvas = np.zeros((max(h1, h2), w1 + w2), np.uint8)
    canvas[:h1, :w1] = img1
    canvas[:h2, w1:] = img2
    shift = np.array([w1, 0.0])
    rng = as_rng(0 if rng is None else rng)

    plt = _pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(12, 6.6 * canvas.shape[0] / canvas.shape[1] + 1.2))
    ax.imshow(canvas, cmap="gray", vmin=0, vmax=255, extent=(-0.5, w1 + w2 - 0.5, canvas.shape[0] - 0.5, -0.5),
              interpolation="nearest")
    ax.axvline(w1 - 0.5, color="w", lw=1.0)

    ids = [k for k in result.H]
    for i, k in enumerate(ids):
        sel = labels == k
        col, mk = plane_style(i)
        a, b = x1[sel], x2[sel] + shift
        ax.plot(np.vstack([a[:, 0], b[:, 0]]), np.vstack([a[:, 1], b[:, 1]]), "-", color=col, lw=0.6, alpha=0.55,
                gid=GID_MATCH_LINE)
        ax.scatter(np.r_[a[:, 0], b[:, 0]], np.r_[a[:, 1], b[:, 1]], s=22, marker=mk, c=col, edgecolors="k",
                   linewidths=0.5, zorder=4, gid=GID_PLANE, label=f"plane {k} ({int(sel.sum())})")
    off = inliers & (labels < 0)
    if off.any():
        pts = np.vstack([x1[off], x2[off] + shift])
        ax.scatter(pts[:, 0], pts[:, 1], s=14, marker="o", c="white", edgecolors="k", linewidths=0.7, zorder=3,
                   gid=GID_OFF_PLANE, label=f"inlier on no plane ({int(off.sum())})")
    out = ~inliers
    if out.any():
        pts = np.vstack([x1[out], x2[out] + shift])
        ax.scatter(pts[:, 0], pts[:, 1], s=30, marker="X", c="black", edgecolors="white", linewidths=0.7, zorder=3,
                   gid=GID_OUTLIER, label=f"outlier ({int(out.sum())})")

    drawn_e = False
    if result.F is not None:  # a homography alone or a pure rotation: no epipolar geometry to draw
        F = np.asarray(result.F, dtype=float)
        pool = np.flatnonzero(labels >= 0) if np.any(labels >= 0) else np.flatnonzero(inliers)
        chosen = np.sort(rng.choice(pool, size=min(int(n_lines), len(pool)), replace=False)) if len(pool) else []
        box1 = (-0.5, w1 - 0.5, -0.5, h1 - 0.5)
        box2 = (-0.5, w2 - 0.5, -0.5, h2 - 0.5)
        first = True
        for idx in chosen:
            k = labels[idx]
            col = plane_style(ids.index(k))[0] if k >= 0 else "white"
            for l, box, off_x in ((F.T @ np.append(x2[idx], 1.0), box1, 0.0), (F @ np.append(x1[idx], 1.0), box2, w1)):
                seg = _clip_line(l, box)
                if seg is None:
                    continue
                ax.plot([seg[0][0] + off_x, seg[1][0] + off_x], [seg[0][1], seg[1][1]], "--", color=col, lw=1.3,
                        zorder=2, gid=GID_LINE, path_effects=_outlined(2.6),
                        label="epipolar lines" if first else None)
                first = False

        e2 = np.asarray(result.e2, dtype=float)
        e1 = left_null_vector(F.T)  # F e1 = 0
        if abs(e1[2]) > 1e-12 and box1[0] <= e1[0] / e1[2] <= box1[1] and box1[2] <= e1[1] / e1[2] <= box1[3]:
            ax.plot([e1[0] / e1[2]], [e1[1] / e1[2]], marker="+", ms=14, mew=2.5, color="crimson", ls="none", zorder=6,
                    gid=GID_EPIPOLE1, path_effects=_outlined(4.0))
        if abs(e2[2]) > 1e-12:
            pe = e2[:2] / e2[2]
            if box2[0] <= pe[0] <= box2[1] and box2[2] <= pe[1] <= box2[3]:
                try:
                    ell = confidence_ellipse(pe, result.covariance_e2(), level)
                except ValueError:  # a linear estimate: no covariance
                    ell = None
                label = "epipoles" + (f", {level:.0%} ellipse of e2" if ell is not None else "")
                ax.plot([pe[0] + w1], [pe[1]], marker="+", ms=14, mew=2.5, color="crimson", ls="none", zorder=6,
                        gid=GID_EPIPOLE, path_effects=_outlined(4.0), label=label)
                if ell is not None:
                    ring = np.vstack([ell, ell[:1]]) + shift
                    ax.plot(ring[:, 0], ring[:, 1], "-", color="crimson", lw=1.5, zorder=6, gid=GID_ELLIPSE,
                            path_effects=_outlined(3.0))
                drawn_e = True
    if title is None:
        n_on = int(np.sum(labels >= 0))
        title = (f"{len(x1)} matches: {n_on} on {len(ids)} plane(s), {int(off.sum())} inliers on no plane, "
                 f"{int(out.sum())} outliers (sigma {result.sigma:.3g} px)")
        if result.F is None:
            title += f"; no F ({result.status})"
        elif not drawn_e:
            title += f"; e2 {_epipole_where(np.asarray(result.e2, dtype=float))}, outside image 2"
    ax.set_title(title, fontsize="medium")
    ax.set_xlim(-0.5, w1 + w2 - 0.5)
    ax.set_ylim(canvas.shape[0] - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.set_xlabel(f"x [px]: image 1 | image 2 (from x = {w1})")
    ax.set_ylabel("y [px]")
    handles, _ = ax.get_legend_handles_labels()
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=min(6, max(1, len(handles))), fontsize="small",
              framealpha=0.9, markerscale=1.3)
    return ax


def _epipole_where(e) -> str:
    if abs(e[2]) < 1e-12 * np.linalg.norm(e):
        return "at infinity"
    return f"at ({e[0] / e[2]:.0f}, {e[1] / e[2]:.0f}) px"


def save_matches_picture(result, x1, x2, image1, image2, path, *, dpi: int = 100, **kwargs):
    """Draw :func:`plot_matches` on a new figure (no pyplot state, no display needed) and save it.

    Args:
        result, x1, x2, image1, image2, kwargs: as :func:`plot_matches`.
        path: the output file; its suffix picks the format (.png, .pdf, .svg, ...); folders are created.
        dpi: dots per inch (the figure is 12 inches wide).

    Returns:
        The path written (a :class:`pathlib.Path`).
    """
    from pathlib import Path

    _pyplot()  # the ImportError that names the extra
    from matplotlib.figure import Figure

    from .matching import load_gray

    img1 = load_gray(image1, "image1")
    img2 = load_gray(image2, "image2")
    h, w = max(img1.shape[0], img2.shape[0]), img1.shape[1] + img2.shape[1]
    fig = Figure(figsize=(12, 12 * h / w + 1.6))
    ax = fig.add_subplot()
    plot_matches(result, x1, x2, img1, img2, ax=ax, **kwargs)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    return path
