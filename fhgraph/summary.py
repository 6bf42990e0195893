"""Readable text for estimates: a dozen lines saying what a TwoViewResult found, without array dumps (numpy only)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["two_view_summary", "pose_summary", "epipole_text", "ellipse_axes", "plane_counts_text"]

_PLANES_PER_LINE = 6


def plane_counts_text(counts: dict, unit: str = "points") -> list[str]:
    """Lines "plane 0: 53 points, plane 1: 41, ..." (six planes a line) for {plane id: count}."""
    items = [f"plane {k}: {int(n)}" + (f" {unit}" if i == 0 else "") for i, (k, n) in enumerate(counts.items())]
    return [", ".join(items[i:i + _PLANES_PER_LINE]) for i in range(0, len(items), _PLANES_PER_LINE)] or ["none"]


def ellipse_axes(cov) -> tuple[float, float, float]:
    """(major, minor, angle): 1-sigma semi-axes (sqrt of the eigenvalues of a (2, 2) covariance, in
    its units' square root) and the major axis' angle in degrees from the x axis, in (-90, 90]."""
    w, V = np.linalg.eigh(np.asarray(cov, dtype=float))
    major, minor = math.sqrt(max(w[1], 0.0)), math.sqrt(max(w[0], 0.0))
    ang = math.degrees(math.atan2(V[1, 1], V[0, 1]))
    if ang <= -90.0:
        ang += 180.0
    elif ang > 90.0:
        ang -= 180.0
    return major, minor, ang


def epipole_text(e2) -> str:
    """The epipole (homogeneous (3,)) as a pixel position, or as a direction when it is at infinity."""
    e = np.asarray(e2, dtype=float)
    if abs(e[2]) > 1e-12 * np.linalg.norm(e) and np.all(np.abs(e[:2] / e[2]) < 1e9):
        return f"({e[0] / e[2]:.2f}, {e[1] / e[2]:.2f}) px"
    d = e[:2] / np.linalg.norm(e[:2])
    return f"at infinity, direction ({d[0]:.4f}, {d[1]:.4f})"


def _matrix_lines(name: str, M) -> list[str]:
    M = np.asarray(M, dtype=float)
    pad = " " * len(name)
    return [f"{name if r == 0 else pad} [" + " ".join(f"{v:11.4e}" for v in M[r]) + " ]" for r in range(3)]


def two_view_summary(result, covariance: bool = True) -> str:
    """A dozen lines about a :class:`fhgraph.TwoViewResult`.

    Matches, inliers (on a plane / on no plane), outliers, the planes with their point counts, the
    noise level sigma used, status, iterations and costs (and the cost (16) over all the inliers as
    labelled when the last refinement ran on fewer: ``labels=None``), F (three rows) and the epipole e2 in view
    2, with the 1-sigma ellipse of its pixel position when ``covariance`` is true and
    ``result.covariance_e2()`` succeeds (it fails for linear estimates and for an epipole too far
    away to have a pixel covariance; the line then says why).
    """
    labels = np.asarray(result.labels)
    inliers = np.asarray(result.inliers, dtype=bool)
    n = len(labels)
    on_plane = int(np.sum(inliers & (labels >= 0)))
    n_in = int(inliers.sum())
    counts = {k: int(np.sum(labels == k)) for k in result.H}
    lines = [
        f"TwoViewResult: method {result.method}" + (f" ({result.parameterization})" if result.method == "joint" else "")
        + f", {n} matches",
        f"  inliers {n_in} ({on_plane} on a plane, {n_in - on_plane} on no plane), outliers {n - n_in}",
        f"  planes {len(result.H)}: " + plane_counts_text(counts)[0],
    ]
    lines += [f"    {more}" for more in plane_counts_text(counts)[1:]]
    lines.append(f"  noise level sigma {result.sigma:.4g} px")
    if str(result.status) == "linear":
        lines.append("  status linear (closed form, no iterations); cost (16) "
                     f"{result.final_cost:.4g} px^2")
    else:
        lines.append(f"  status {result.status} after {result.iterations} iterations; cost (16) "
                     f"{result.initial_cost:.4g} -> {result.final_cost:.4g} px^2")
        labelled = float(np.sum(np.asarray(result.residuals, dtype=float)[inliers] ** 2))
        if abs(labelled - result.final_cost) > 1e-9 * max(1.0, labelled):  # the last refinement ran on a subset
            lines.append(f"    (of the last refinement, on its own matches; over all inliers as labelled "
                         f"{labelled:.4g} px^2)")
    if result.F is None:  # a calibrated pure rotation, or one homography without intrinsics
        why = "the matches show no translation" if str(result.status) == "rotation_only" else \
            "one homography holds the matches, F is not determined"
        lines.append(f"  F and e2: none ({result.status}: {why})")
        if str(result.status) == "homography_only":
            lines += ["  " + s for s in _matrix_lines("H[0] ", result.H[0])]
        return "\n".join(lines)
    lines += ["  " + s for s in _matrix_lines("F ", result.F)]
    e_line = f"  e2 {epipole_text(result.e2)}"
    if covariance:
        try:
            major, minor, ang = ellipse_axes(result.covariance_e2())
            e_line += f"; 1-sigma ellipse semi-axes {major:.3g} x {minor:.3g} px, major axis at {ang:.0f} deg"
        except ValueError as exc:
            why = "no covariance (closed-form estimate)" if result.method == "linear" else \
                " ".join(str(exc).split())[:80]
            e_line += f"; {why}"
    lines.append(e_line)
    return "\n".join(lines)


def _axis_angle(R: np.ndarray) -> tuple[float, np.ndarray]:
    """(angle in degrees, unit axis) of a rotation matrix (axis (0, 0, 1) for the identity)."""
    c = max(-1.0, min(1.0, 0.5 * (float(np.trace(R)) - 1.0)))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    n = np.linalg.norm(w)
    if n < 1e-12:
        if c > 0:
            return 0.0, np.array([0.0, 0.0, 1.0])
        axis = np.sqrt(np.maximum(np.diag(R) + 1.0, 0.0) / 2.0)  # a half turn: R = 2 a a^T - I
        i = int(np.argmax(axis))
        axis = np.sign(R[i]) * axis if axis[i] > 0 else axis
        return 180.0, axis / np.linalg.norm(axis)
    return math.degrees(math.atan2(0.5 * n, c)), w / n


def pose_summary(result, covariance: bool = True) -> str:
    """The calibrated pose of a result (K given): R as axis-angle in degrees, the translation
    direction t (X2 = R X1 + t, |t| = 1) and each plane's n_k (n_k^T X1 = 1, baseline units), with
    1-sigma uncertainties from ``covariance_pose`` / ``covariance_normal`` when ``covariance`` is
    true and the query succeeds: the rotation's (RMS over the three axes of the rotation vector) and
    the translation direction's (RMS over its two tangent directions), in degrees; n_k per entry."""
    if result.R is None:
        return "  no calibrated pose (no intrinsics given)"
    angle, axis = _axis_angle(np.asarray(result.R))
    lines = []
    C = None
    if covariance:
        try:
            C = result.covariance_pose()
        except ValueError as exc:
            lines.append(f"  (no pose covariance: {' '.join(str(exc).split())[:80]})")
    rot = f"  R: {angle:.4f} deg about ({axis[0]:+.4f}, {axis[1]:+.4f}, {axis[2]:+.4f})"
    if C is not None:
        rot += f" +- {math.degrees(math.sqrt(np.trace(C[:3, :3]) / 3.0)):.3g} deg"
    lines.insert(0, rot)
    if result.t is None:
        lines.append(f"  t: none ({result.status}: no translation)")
    else:
        t = np.asarray(result.t)
        tl = f"  t: ({t[0]:+.4f}, {t[1]:+.4f}, {t[2]:+.4f})"
        if C is not None and C.shape[0] >= 5:
            tl += f" +- {math.degrees(math.sqrt(np.trace(C[3:, 3:]) / 2.0)):.3g} deg in direction"
        lines.append(tl)
    for k in sorted(result.n or {}):
        v = np.asarray(result.n[k])
        nl = f"  n[{k}]: ({v[0]:+.4f}, {v[1]:+.4f}, {v[2]:+.4f})"
        if covariance:
            try:
                sd = np.sqrt(np.maximum(np.diag(result.covariance_normal(k)), 0.0))
                nl += f" +- ({sd[0]:.2g}, {sd[1]:.2g}, {sd[2]:.2g})"
            except ValueError:
                pass
        lines.append(nl)
    return "\n".join(lines)
