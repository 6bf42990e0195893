"""Evaluation on a calibrated multi-view sequence: the paper's Tables II and III and a Table "H".

For every pair of views (i < j) sharing at least ``min_points`` tracks, three estimates of F (and
the plane homographies) are compared with the calibrated F ("CALI", from the cameras):

* SIMU: ``fhgraph.estimate(method="joint")``; LM: ``method="separate"``; NORM: ``method="linear"``.
* ``distance``: Zhang's distance to CALI (:func:`fhgraph.metrics.zhang_distance`), pixels;
* ``epipole_error``: distance in view 2 between the estimated and the calibrated epipole, pixels;
* ``f_error``: eq. (18) on the points projected from the 3D points by the two cameras, pixels;
* ``h_error``: per plane, eq. (17) of the estimated H_k on that plane's points taken as the
  projections of their 3D points by the two cameras (every method measured against the same
  camera-consistent points), pixels.

Plane labels: ``planes="3d"`` labels the tracks once for the whole sequence by sequential RANSAC on
the 3D points (global ids); ``planes="2d"`` detects planes in each pair's matches
(:func:`fhgraph.detect_planes`). Either way, each pair's labels are then verified by the
homography itself in pixels (:func:`fhgraph.verify_labels`): a point whose Sampson error (15) exceeds
sigma^2 chi2_2(level) goes back to -1, and planes left with fewer than 8 points are dropped.
The 2D detection's noise level matters: on the Corridor the matches show about 0.24 px, and
detecting at the evaluation's 0.5 px merges planes (mean distance to CALI: SIMU 5.79 against LM
5.09); ``detect_sigma="estimate"`` (per pair, from its matches) gives SIMU 5.05.
With ``planes="3d"``, ``detect_sigma`` sets the verification's noise level alone. Verifying at each
pair's measured noise (``"estimate"``) instead of the fixed 0.5 px keeps fewer plane points (Corridor
105 against 118 per pair) and moves the mean distance to CALI (SIMU / LM / RELIEF): Corridor 4.18 /
5.05 / 4.25 -> 4.58 / 5.05 / 4.61, Wadham 0.633 / 0.482 / 0.469 -> 0.598 / 0.482 / 0.464, Merton II
0.610 / 0.489 / 0.450 -> 0.651 / 0.489 / 0.521 (the 3D RANSAC labels hold real planes' relief, which the
measured noise, 0.1-0.3 px, rejects); the fixed level stays the default.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .api import estimate
from .front_end import detect_planes, robust_sigma
from ._progress import draw
from .geometry import fundamental_from_cameras, left_null_vector, project
from .metrics import epipolar_error, transfer_error, zhang_distance
from .verify import verify_labels

__all__ = ["EvaluationOptions", "evaluate_sequence", "format_tables", "plane_points_text", "PAPER", "METHODS",
           "PAPER_METHODS", "LEGEND"]

#: the table rows: name -> the fhgraph.estimate arguments of that method (SIMU, LM and NORM are the
#: paper's; RELIEF is the joint estimate with each plane's relief estimated, fhgraph.geometry.relief)
METHODS = {"SIMU": {"method": "joint"}, "LM": {"method": "separate"}, "NORM": {"method": "linear"},
           "RELIEF": {"method": "joint", "relief": "estimate"}}
#: the methods of the paper's tables
PAPER_METHODS = ("SIMU", "LM", "NORM")

#: The paper's numbers (Chen and Suter 2009, Tables II and III; ERRATA.md).
PAPER = {
    "pair": (3, 4),
    "table2": {"CALI-SIMU": 0.7270, "CALI-LM": 1.3982, "CALI-NORM": 3.5602, "SIMU-LM": 0.8251,
               "SIMU-NORM": 4.1752, "LM-NORM": 4.3356},
    "table2_epipole": {"SIMU": 0.5232, "LM": 1.3065, "NORM": 2.4146},
    "table3": {"CALI-SIMU": (2.9246, 4.8752), "CALI-LM": (3.5024, 9.8456), "CALI-NORM": (5.0040, 14.4759),
               "SIMU-LM": (1.2501, 1.5879), "SIMU-NORM": (3.7667, 5.9013), "LM-NORM": (3.5436, 5.2110)},
    "table3_epipole": {"SIMU": (2.7301, 4.8439), "LM": (3.0088, 7.9934), "NORM": (3.9017, 8.5121)},
}

_PAIRS = ("SIMU-LM", "SIMU-NORM", "LM-NORM")

#: What each name in the tables and pictures means (one line each).
LEGEND = {
    "CALI": "the F of the calibrated cameras (from the dataset's P matrices): the reference",
    "SIMU": "F and all plane homographies estimated jointly, compatible by construction (the paper; "
            "method='joint')",
    "LM": "F alone by Sampson Levenberg-Marquardt on all points, each H alone on its plane (method='separate')",
    "NORM": "normalized 8-point F and normalized DLT homographies, closed form (method='linear')",
    "RELIEF": "SIMU with each plane's relief estimated from its points, added along the epipolar lines "
              "(relief='estimate')",
    "LINKED": "all pairs in one graph, their homographies linked by composition (ViewGraph)",
    "eq. (17)": "a homography's transfer error, px: RMS distance of the true x2 to H x1 (true x1)",
    "eq. (18)": "F's epipolar error, px: RMS distance of the true x2 to the line F x1 and of x1 to F^T x2",
}


@dataclass(frozen=True)
class EvaluationOptions:
    """Settings of :func:`evaluate_sequence`.

    sigma: noise of the corners, pixels (the label verification threshold and the estimates' sigma).
    level: chi-square level of the label verification. min_points: pairs sharing fewer tracks are
    skipped. min_plane_points: a plane needs this many verified points in a pair to be used.
    plane_threshold: 3D RANSAC distance in world units (None: :func:`default_plane_threshold`).
    samples: Zhang distance samples each way. seed: seeds the plane RANSAC and the Zhang sampling.
    detect_sigma: the noise level of the label verification and (planes="2d") of the detection,
    pixels, or "estimate" (per pair, from its matches: :func:`fhgraph.front_end.robust_sigma`); None:
    sigma (see the module docstring for what "estimate" does to the 3D labels).
    """

    sigma: float = 0.5
    level: float = 0.99
    min_points: int = 20
    min_plane_points: int = 8
    plane_threshold: float | None = None
    samples: int = 50_000
    seed: int = 0
    detect_sigma: float | str | None = None

    def __post_init__(self):
        d = self.detect_sigma
        if d is not None and d != "estimate" and (isinstance(d, bool) or not isinstance(d, (int, float)) or not d > 0):
            raise ValueError(f"detect_sigma: expected a positive number of pixels, 'estimate' or None, got {d!r}")


def default_plane_threshold(X: np.ndarray) -> float:
    """3D plane RANSAC threshold: 0.1 at the Corridor's scale, scaled with the points' spread.

    The Corridor's 3D points have a median distance of about 11.9 units to their centroid. Tight
    labels matter more than many points: over the 55 pairs (sigma 0.5 px), 0.1 gave a mean SIMU
    distance to CALI of 4.17 px and a median SIMU H error of 0.355 px, 0.2 gave 4.23 / 0.58 and 0.3
    gave 4.21 / 0.66 (LM: 5.05 px at every threshold). Other reconstructions get the same fraction
    of their own spread.
    """
    spread = float(np.median(np.linalg.norm(X - X.mean(axis=0), axis=1)))
    return 0.1 * spread / _CORRIDOR_SPREAD


_CORRIDOR_SPREAD = 11.93


def _epipole(F):
    e = left_null_vector(F)
    return e[:2] / e[2] if abs(e[2]) > 1e-15 else np.array([np.inf, np.inf])


def add_method(rec: dict, seq, name: str, F, H: dict, labels, opts, image_size) -> None:
    """Fill one method's F, H and error entries of a pair record."""
    i, j = rec["views"]
    rows = np.asarray(rec["tracks"])
    rec["F"][name] = np.asarray(F).tolist()
    rec["H"][name] = {str(k): np.asarray(Hk).tolist() for k, Hk in H.items()}
    if seq.P is None:
        return
    Fc = fundamental_from_cameras(seq.P[i], seq.P[j])
    rec["F"]["CALI"] = Fc.tolist()
    rec["distance"][name] = zhang_distance(F, Fc, image_size, samples=opts.samples, rng=opts.seed)
    rec["epipole_error"][name] = float(np.linalg.norm(_epipole(F) - _epipole(Fc)))
    if seq.points3d is not None:
        X = seq.points3d[rows]
        y1, y2 = project(seq.P[i], X), project(seq.P[j], X)
        rec["f_error"][name] = epipolar_error(F, y1, y2)
        rec["h_error"][name] = {str(k): transfer_error(Hk, y1[labels == k], y2[labels == k]) for k, Hk in H.items()}


def evaluate_pair(seq, i: int, j: int, labels_global, planes: str, opts: EvaluationOptions, image_size) -> dict:
    """One pair's record (the JSON layout of :func:`evaluate_sequence`)."""
    x1, x2, rows = seq.pair(i, j)
    s_det = opts.sigma
    if opts.detect_sigma == "estimate":
        s_det = robust_sigma(x1, x2)
    elif opts.detect_sigma is not None:
        s_det = float(opts.detect_sigma)
    if planes == "3d":
        given = labels_global[rows].copy()
    else:
        given = detect_planes(x1, x2, sigma=s_det, rng=opts.seed)
    labels, _ = verify_labels(x1, x2, given, sigma=s_det, level=opts.level)
    for k in np.unique(labels[labels >= 0]):
        if np.sum(labels == k) < opts.min_plane_points:
            labels[labels == k] = -1
    rec = {"views": [int(i), int(j)], "points": int(len(rows)), "tracks": rows.tolist(),
           "labels": labels.tolist(), "detect_sigma": float(s_det),
           "plane_points": {str(k): int((labels == k).sum()) for k in np.unique(labels[labels >= 0])},
           "plane_points_given": {str(k): int((given == k).sum()) for k in np.unique(given[given >= 0])},
           "F": {}, "H": {}, "distance": {}, "epipole_error": {}, "f_error": {}, "h_error": {}, "pairwise": {}}
    for name, kwargs in METHODS.items():
        r = estimate(x1, x2, labels, sigma=opts.sigma, **kwargs)
        add_method(rec, seq, name, r.F, r.H, labels, opts, image_size)
    for key in _PAIRS:
        a, b = key.split("-")
        rec["pairwise"][key] = zhang_distance(np.asarray(rec["F"][a]), np.asarray(rec["F"][b]), image_size,
                                              samples=opts.samples, rng=opts.seed)
    return rec


def _stats(values) -> dict:
    v = np.asarray(values, dtype=float)
    if len(v) == 0:
        return {"mean": None, "var": None, "median": None, "n": 0}
    return {"mean": float(v.mean()), "var": float(v.var(ddof=1)) if len(v) > 1 else 0.0,
            "median": float(np.median(v)), "n": int(len(v))}


def evaluate_sequence(seq, *, planes: str = "3d", pairs=None, image_size=None, options=None,
                      progress: bool = True, linked: bool = False, links=("homography",)) -> dict:
    """Evaluate NORM, LM and SIMU on every pair of a sequence (or the given ``pairs``).

    Args:
        seq: a :class:`fhgraph.datasets.Sequence` with cameras (for CALI).
        planes: "3d" (RANSAC on the 3D points, global labels) or "2d" (per-pair detection).
        pairs: optional list of (i, j); default all i < j.
        image_size: (W, H) for the Zhang distance; default the sequence's image size.
        options: :class:`EvaluationOptions` or a dict of its fields.
        progress: draw a progress bar on stderr.
        linked: also solve all evaluated pairs in one :class:`fhgraph.ViewGraph` with links between
            pairs (``links``, default homography composition) and add a "LINKED" method; needs
            global plane labels (``planes="3d"``).

    Returns:
        A JSON-ready dict: {"dataset", "image_size", "view_names", "planes", "pairs": [...],
        "skipped": [[i, j, n], ...], "summary": {"distance", "epipole_error", "f_error", "pairwise":
        {method: {"mean", "var", "median", "n"}}, "h_error": {method: {...}} over all (pair, plane)}}.
    """
    from .datasets import plane_labels_from_points3d
    from .options import as_options

    opts = as_options(options, EvaluationOptions)
    if planes not in ("2d", "3d"):
        raise ValueError(f"planes: expected '2d' or '3d', got {planes!r}")
    if image_size is None:
        image_size = seq.image_size
    if image_size is None:
        raise ValueError("image_size: the sequence has no images; give the image size (W, H) in pixels")
    if seq.P is None:
        raise ValueError(f"seq: the sequence {seq.name!r} has no cameras (P files); CALI cannot be computed")
    labels_global = None
    if planes == "3d":
        if seq.points3d is None:
            raise ValueError(f"planes: '3d' needs the 3D points (p3d) of the sequence {seq.name!r}; use '2d'")
        thr = opts.plane_threshold or default_plane_threshold(seq.points3d)
        labels_global = plane_labels_from_points3d(seq.points3d, threshold=thr, rng=opts.seed)
    if pairs is None:
        pairs = [(i, j) for i in range(seq.n_views) for j in range(i + 1, seq.n_views)]
    records, skipped = [], []
    label = f"{seq.name}: {len(pairs)} pairs"
    for n_done, (i, j) in enumerate(pairs):
        draw(n_done, len(pairs), label, progress)
        n = int(np.sum((seq.tracks[:, i] >= 0) & (seq.tracks[:, j] >= 0)))
        if n < opts.min_points:
            skipped.append([int(i), int(j), n])
            continue
        records.append(evaluate_pair(seq, i, j, labels_global, planes, opts, image_size))
    draw(len(pairs), len(pairs), label, progress)
    names_all = list(METHODS)
    link_info = None
    if linked:
        if planes != "3d":
            raise ValueError("linked: needs global plane labels shared by all pairs; use planes='3d'")
        link_info = _add_linked(seq, records, opts, image_size, links)
        names_all.append("LINKED")
    summary = {}
    for key in ("distance", "epipole_error", "f_error", "pairwise"):
        names = _PAIRS if key == "pairwise" else names_all
        summary[key] = {m: _stats([r[key][m] for r in records if m in r[key]]) for m in names}
    summary["h_error"] = {m: _stats([v for r in records for v in r["h_error"].get(m, {}).values()])
                          for m in names_all}
    doc = {"dataset": seq.name, "image_size": [int(image_size[0]), int(image_size[1])],
           "view_names": list(seq.view_names), "planes": planes, "pairs": records, "skipped": skipped,
           "summary": summary}
    if link_info is not None:
        doc["linked"] = link_info
    return doc


def _add_linked(seq, records, opts, image_size, links) -> dict:
    """Solve all pairs in one linked ViewGraph; add "LINKED" to every record."""
    from .viewgraph import ViewGraph

    g = ViewGraph(sigma=opts.sigma)
    for rec in records:
        i, j = rec["views"]
        x1, x2, rows = seq.pair(i, j)
        g.add_pair(i, j, x1, x2, np.asarray(rec["labels"]), tracks=rows)
    res = g.optimize(links=links)
    for rec in records:
        r = res.pairs[tuple(rec["views"])]
        add_method(rec, seq, "LINKED", r.F, r.H, np.asarray(rec["labels"]), opts, image_size)
    return {"links": res.links, "status": str(res.status), "iterations": res.iterations,
            "skipped": [[list(t), why] for t, why in res.skipped]}


def _names(doc):
    return list(METHODS) + (["LINKED"] if "linked" in doc else [])


def _distance_rows(doc) -> list[str]:
    """Rows of the distance tables: each method against CALI, then the pairs of methods."""
    return [f"CALI-{m}" for m in _names(doc)] + list(_PAIRS)


def _fmt(x, w=8):
    return f"{x:{w}.4f}" if x is not None else " " * (w - 3) + "n/a"


def plane_points_text(counts: dict) -> str:
    """{"0": 53, "1": 41} as "plane 0: 53, plane 1: 41 points" ("none" when empty)."""
    if not counts:
        return "none"
    return ", ".join(f"plane {k}: {n}" for k, n in counts.items()) + " points"


def _legend_lines(doc) -> list[str]:
    names = ["CALI"] + _names(doc) + ["eq. (17)", "eq. (18)"]
    w = max(len(n) for n in names)
    return ["What the names mean:"] + [f"  {n:{w}s}  {LEGEND[n]}" for n in names]


def format_tables(doc: dict, pair=(3, 4), paper: bool = True) -> str:
    """Tables II, III and H as text, each beside the paper's numbers where it has them.

    The rows come from the methods in ``doc`` (:data:`METHODS`, plus LINKED when present) and the
    legend lines from :data:`LEGEND`: a new method is a new entry there, not new table code.
    """
    out = _legend_lines(doc) + [""]
    rec = next((r for r in doc["pairs"] if tuple(r["views"]) == tuple(pair)), None)
    show_paper = paper and tuple(pair) == PAPER["pair"]
    rows = _distance_rows(doc)
    if rec is None:
        out.append(f"Table II: pair {pair} was not evaluated")
    else:
        on = sum(rec["plane_points"].values())
        out.append(f"Table II - views {pair[0]}-{pair[1]}, {rec['points']} points, {on} on "
                   f"{len(rec['plane_points'])} planes: Zhang distance, px" + ("   [paper]" if show_paper else ""))
        out.append(f"  ({plane_points_text(rec['plane_points'])})")
        for key in rows:
            a, b = key.split("-")
            v = rec["distance"].get(b) if a == "CALI" else rec["pairwise"][key]
            p = f"   [{PAPER['table2'][key]:.4f}]" if show_paper and key in PAPER["table2"] else ""
            out.append(f"  {key:10s} {_fmt(v)}{p}")
        out.append("  epipole error (distance to CALI's epipole in view 2), px" + ("   [paper]" if show_paper else ""))
        for m in _names(doc):
            p = f"   [{PAPER['table2_epipole'][m]:.4f}]" if show_paper and m in PAPER["table2_epipole"] else ""
            out.append(f"  {m:10s} {_fmt(rec['epipole_error'].get(m))}{p}")
    s = doc["summary"]
    n = len(doc["pairs"])
    out.append("")
    out.append(f"Table III - mean (variance) over {n} pairs: Zhang distance, px" + ("   [paper]" if paper else ""))
    for key in rows:
        a, b = key.split("-")
        st = s["distance"][b] if a == "CALI" else s["pairwise"][key]
        p = "   [{:.4f} ({:.4f})]".format(*PAPER["table3"][key]) if paper and key in PAPER["table3"] else ""
        out.append(f"  {key:10s} {_fmt(st['mean'])} ({_fmt(st['var'], 7)}){p}")
    out.append("  epipole error, px" + ("   [paper]" if paper else ""))
    for m in _names(doc):
        st = s["epipole_error"][m]
        p = "   [{:.4f} ({:.4f})]".format(*PAPER["table3_epipole"][m]) if paper and m in PAPER["table3_epipole"] else ""
        out.append(f"  {m:10s} {_fmt(st['mean'])} ({_fmt(st['var'], 7)}){p}")
    if paper:
        d = {m: s["distance"][m]["mean"] for m in PAPER_METHODS}
        out.append("  ours - paper (mean distance to CALI): " + ", ".join(
            f"{m} {d[m] - PAPER['table3']['CALI-' + m][0]:+.3f}" for m in PAPER_METHODS))
    if "linked" in doc:
        dl = [r["distance"]["LINKED"] - r["distance"]["SIMU"] for r in doc["pairs"]]
        out.append(f"  LINKED - SIMU: mean {np.mean(dl):+.4f} px, better on {sum(d < 0 for d in dl)} of {len(dl)} "
                   f"pairs; links: {', '.join(map(str, doc['linked']['links']))}")
    out.append("")
    out.append("Table H - eq. (17) of each plane's H on its camera-consistent points, px (mean, median over "
               f"{s['h_error']['SIMU']['n']} plane-pairs)")
    for m in _names(doc):
        st = s["h_error"][m]
        out.append(f"  {m:10s} mean {_fmt(st['mean'])}  median {_fmt(st['median'])}")
    out.append("")
    out.append("Eq. (18) on the camera-consistent points, px (mean, median)")
    for m in _names(doc):
        st = s["f_error"][m]
        out.append(f"  {m:10s} mean {_fmt(st['mean'])}  median {_fmt(st['median'])}")
    if doc.get("skipped"):
        out.append("")
        out.append("skipped (fewer shared points than the minimum): " +
                   ", ".join(f"views {i}-{j} ({n} points)" for i, j, n in doc["skipped"]))
    return "\n".join(out)
