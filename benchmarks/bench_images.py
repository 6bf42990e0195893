"""From two photos: ``fhgraph.match`` + ``fhgraph.estimate(x1, x2, None)`` against OpenCV's own pipeline.

On bundled Corridor pairs (512 x 512), side by side in one run:

* **time** in-process, wall clock: ours = ``fhgraph.match(a, b)`` (SIFT, ratio 0.8, mutual check) +
  ``fhgraph.estimate(x1, x2, None)`` (the defaults, as ``fhgraph images``); OpenCV = ``cv2.SIFT_create(8000)`` on both
  images + brute-force 2-NN + ratio test 0.8 + ``cv2.findFundamentalMat(USAC_MAGSAC, 1 px, 0.999,
  10000 iterations)``. Interleaved, order alternating, median of ``REPEATS`` runs each; the images
  are decoded from PNG inside both timings.
* **F**: Zhang distance (``fhgraph.metrics.zhang_distance``, 50000 samples) to the F of the dataset's
  cameras (``fundamental_from_cameras(P_i, P_j)``), of our F and of MAGSAC's F on **the same
  matches** (ours). The plane search is random (``rng``, default 0): a second table gives the F ratio and
  the planes found for rng = 0..4 on the same matches (MAGSAC's F is OpenCV's, deterministic).
* **planes**: the ground-truth plane of a match: it is triangulated with the cameras
  (``cv2.triangulatePoints``, reprojection error < 2 px in both views) and belongs to a 3D plane of
  ``plane_labels_from_points3d(points3d, threshold=CORRIDOR_PLANE_THRESHOLD, rng=0)`` (refit by
  ``plane_fit``) when it lies within that threshold of it (the nearest one). A ground-truth plane
  with >= 20 matches is *found* when an estimated plane takes most of its points from it (a
  plurality, and at least half of the estimated plane's points).
  Planes that the images cannot tell apart are also scored as one (**groups**): the exact
  homography of a ground-truth plane is that of its fitted 3D plane through the two cameras (DLT on
  the plane's 3D points moved onto it and projected); planes g and h are indistinguishable in a
  pair when at least half of h's matches pass g's homography at the measured noise (Sampson error
  (15) below sigma^2 chi2_2(0.99)) as often as half the rate they pass their own, and the other way
  round; a group (connected planes) with >= 20 matches of its big planes is found when an
  estimated plane takes a plurality and at least half of its points from the group.
* **More pairs**: the same F ratio and plane counts over every pair (i, j) of the 11 frames with
  j - i in (1, 2, 4, 6, 8) (34 pairs), for the default sigma="auto" (also that of ``fhgraph
  images``) and sigma="estimate", no timing.
* **CLI**: wall time of the whole ``python -m fhgraph.cli images A B`` process (with and without
  ``--plot``), median of 3.

Writes benchmarks/results/images.md. Run: ``PYTHONPATH=$PWD python benchmarks/bench_images.py``.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

import fhgraph
from fhgraph.datasets import CORRIDOR_PLANE_THRESHOLD, corridor, plane_labels_from_points3d
from fhgraph.datasets.planes3d import plane_fit
from fhgraph.detection import chi2_quantile
from fhgraph.geometry import dlt_homography, fundamental_from_cameras, project, sampson_H
from fhgraph.metrics import zhang_distance

PAIRS = [(0, 4), (0, 2), (3, 4), (2, 6), (5, 9), (0, 8)]
MORE_PAIRS = [(i, j) for i in range(11) for j in range(i + 1, 11) if j - i in (1, 2, 4, 6, 8)]
REPEATS = 5
#: the plane detection's seeds of the seed table (rng = 0 .. SEEDS - 1; the library's default is 0)
SEEDS = 5
OUT = Path(__file__).resolve().parent / "results" / "images.md"


def opencv_pipeline(p1, p2):
    a, b = cv2.imread(str(p1), cv2.IMREAD_GRAYSCALE), cv2.imread(str(p2), cv2.IMREAD_GRAYSCALE)
    sift = cv2.SIFT_create(nfeatures=8000)
    k1, d1 = sift.detectAndCompute(a, None)
    k2, d2 = sift.detectAndCompute(b, None)
    good = [m[0] for m in cv2.BFMatcher(cv2.NORM_L2).knnMatch(d1, d2, k=2)
            if len(m) == 2 and m[0].distance < 0.8 * m[1].distance]
    x1 = np.array([k1[m.queryIdx].pt for m in good])
    x2 = np.array([k2[m.trainIdx].pt for m in good])
    F, _ = cv2.findFundamentalMat(x1, x2, cv2.USAC_MAGSAC, 1.0, 0.999, 10000)
    return F


def ours(p1, p2):
    m = fhgraph.match(p1, p2)
    return m, fhgraph.estimate(m.x1, m.x2, None)


def ground_truth(seq, i, j, x1, x2, planes, thr):
    X = cv2.triangulatePoints(seq.P[i], seq.P[j], x1.T, x2.T)
    X = (X[:3] / X[3]).T
    rep = np.maximum(np.linalg.norm(project(seq.P[i], X) - x1, axis=1), np.linalg.norm(project(seq.P[j], X) - x2, axis=1))
    D = np.abs(np.array([X @ p[:3] + p[3] for p in planes]))
    return np.where((D.min(axis=0) < thr) & (rep < 2.0), D.argmin(axis=0), -1)


def found_planes(gt, labels, ids, min_matches=20):
    big = [g for g in range(gt.max() + 1) if np.sum(gt == g) >= min_matches]
    hit = set()
    for k in ids:
        sel = labels == k
        g, c = np.unique(gt[sel][gt[sel] >= 0], return_counts=True)
        if len(g) and c.max() >= 0.5 * sel.sum():
            hit.add(int(g[c.argmax()]))
    return big, [g for g in big if g in hit]


def plane_homography(P1, P2, plane, X):
    """The exact homography (view 1 -> view 2) of a 3D plane (n, d): DLT on the points X moved onto it."""
    n, d = plane[:3], plane[3]
    Xp = X - (X @ n + d)[:, None] * n[None, :]
    return dlt_homography(project(P1, Xp), project(P2, Xp))


def indistinguishable_groups(seq, i, j, x1, x2, gt, planes, L3d, sigma):
    """Groups (list of sets of ground-truth plane ids) of the planes the pair cannot tell apart."""
    ids = [g for g in range(gt.max() + 1) if np.sum(gt == g) >= 4]
    H = {g: plane_homography(seq.P[i], seq.P[j], planes[g], seq.points3d[L3d == g]) for g in ids}
    t = sigma**2 * chi2_quantile(0.99, 2)
    rate = {(g, h): float(np.mean(sampson_H(H[g], x1[gt == h], x2[gt == h]) < t)) for g in ids for h in ids}
    parent = {g: g for g in ids}

    def root(g):
        while parent[g] != g:
            g = parent[g]
        return g

    for g in ids:
        for h in ids:
            if g < h and rate[(g, h)] >= 0.5 * rate[(h, h)] and rate[(h, g)] >= 0.5 * rate[(g, g)]:
                parent[root(h)] = root(g)
    groups: dict = {}
    for g in ids:
        groups.setdefault(root(g), set()).add(g)
    return list(groups.values())


def groups_text(groups) -> str:
    return ", ".join("+".join(str(g) for g in sorted(G)) for G in groups) or "none"


def found_groups(gt, labels, ids, groups, min_matches=20):
    """(big groups, found groups): groups holding a plane of >= min_matches matches, and those an
    estimated plane takes a plurality and at least half of its points from."""
    big = [G for G in groups if any(np.sum(gt == g) >= min_matches for g in G)]
    member = np.full(gt.max() + 2, -1)
    for n, G in enumerate(big):
        for g in G:
            member[g] = n
    hit = set()
    for k in ids:
        sel = labels == k
        grp = member[gt[sel][gt[sel] >= 0]]
        grp = grp[grp >= 0]
        if len(grp):
            v, c = np.unique(grp, return_counts=True)
            if c.max() >= 0.5 * sel.sum():
                hit.add(int(v[c.argmax()]))
    return big, [big[n] for n in sorted(hit)]


def cli_time(p1, p2, plot: bool) -> float:
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(3):
            cmd = [sys.executable, "-m", "fhgraph.cli", "images", str(p1), str(p2)]
            if plot:
                cmd += ["--plot", str(Path(tmp) / "m.png")]
            t = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True)
            times.append(time.perf_counter() - t)
    return float(np.median(times))


def more_pairs(seq, planes, L3d, thr) -> dict:
    """F ratio to MAGSAC and plane counts over MORE_PAIRS for sigma="estimate" and sigma="auto"."""
    out = {"estimate": [], "auto": []}
    for i, j in MORE_PAIRS:
        m = fhgraph.match(seq.image_paths[i], seq.image_paths[j])
        Fc = fundamental_from_cameras(seq.P[i], seq.P[j])
        magsac, _ = cv2.findFundamentalMat(m.x1, m.x2, cv2.USAC_MAGSAC, 1.0, 0.999, 10000)
        z_mag = zhang_distance(magsac, Fc, seq.image_size, samples=50_000, rng=0)
        gt = ground_truth(seq, i, j, m.x1, m.x2, planes, thr)
        for sig in out:
            r = fhgraph.estimate(m.x1, m.x2, None, sigma=sig)
            big, hit = found_planes(gt, r.labels, list(r.H))
            gbig, ghit = found_groups(gt, r.labels, list(r.H),
                                      indistinguishable_groups(seq, i, j, m.x1, m.x2, gt, planes, L3d, r.sigma))
            out[sig].append(dict(ratio=zhang_distance(r.F, Fc, seq.image_size, samples=50_000, rng=0) / z_mag,
                                 big=len(big), hit=len(hit), gbig=len(gbig), ghit=len(ghit)))
    return out


def main() -> None:
    seq = corridor()
    thr = CORRIDOR_PLANE_THRESHOLD
    L = plane_labels_from_points3d(seq.points3d, threshold=thr, rng=0)
    planes = [plane_fit(seq.points3d[L == k]) for k in range(L.max() + 1)]
    rows = []
    for i, j in PAIRS:
        p1, p2 = seq.image_paths[i], seq.image_paths[j]
        t_ours, t_cv, t_match = [], [], []
        for rep in range(REPEATS):
            for which in ((0, 1) if rep % 2 == 0 else (1, 0)):
                t = time.perf_counter()
                if which == 0:
                    m, r = ours(p1, p2)
                    t_ours.append(time.perf_counter() - t)
                else:
                    opencv_pipeline(p1, p2)
                    t_cv.append(time.perf_counter() - t)
            t = time.perf_counter()
            fhgraph.match(p1, p2)
            t_match.append(time.perf_counter() - t)
        Fc = fundamental_from_cameras(seq.P[i], seq.P[j])
        magsac, _ = cv2.findFundamentalMat(m.x1, m.x2, cv2.USAC_MAGSAC, 1.0, 0.999, 10000)
        z_ours = zhang_distance(r.F, Fc, seq.image_size, samples=50_000, rng=0)
        z_mag = zhang_distance(magsac, Fc, seq.image_size, samples=50_000, rng=0)
        gt = ground_truth(seq, i, j, m.x1, m.x2, planes, thr)
        big, hit = found_planes(gt, r.labels, list(r.H))
        groups = indistinguishable_groups(seq, i, j, m.x1, m.x2, gt, planes, L, r.sigma)
        gbig, ghit = found_groups(gt, r.labels, list(r.H), groups)
        seeds = []  # the plane search is random: the same matches with rng = 0..SEEDS-1 (0 is the default)
        for seed in range(SEEDS):
            rs = r if seed == 0 else fhgraph.estimate(m.x1, m.x2, None, rng=seed)
            seeds.append((zhang_distance(rs.F, Fc, seq.image_size, samples=50_000, rng=0) / z_mag,
                          len(found_planes(gt, rs.labels, list(rs.H))[1])))
        rows.append(dict(pair=f"{i}-{j}", seeds=seeds, n=len(m.x1), planes=len(r.H), outliers=int((~r.inliers).sum()),
                         sigma=r.sigma, z_ours=z_ours, z_mag=z_mag, big=big, hit=hit, gbig=gbig, ghit=ghit,
                         gt_counts={g: int(np.sum(gt == g)) for g in big},
                         t_ours=np.median(t_ours), t_match=np.median(t_match), t_cv=np.median(t_cv)))
        print(rows[-1], flush=True)
    p1, p2 = seq.image_paths[0], seq.image_paths[4]
    cli_plain, cli_plot = cli_time(p1, p2, False), cli_time(p1, p2, True)
    more = more_pairs(seq, planes, L, thr)

    lines = ["# From two photos: fhgraph.match + estimate(None) against OpenCV SIFT + ratio + MAGSAC", "",
             "Written by `benchmarks/bench_images.py` (its docstring says what is measured). Corridor frames, "
             "512 x 512 px; times in ms, median of "
             f"{REPEATS} interleaved runs; machine shared (2 cores, other jobs running): ratios are the measure.", "",
             "| pair | matches | planes | outliers | sigma px | Zhang ours px | Zhang MAGSAC px | ours / MAGSAC "
             "| GT planes >= 20 (matches) | found | groups found | match ms | match+estimate ms | OpenCV ms | time ratio |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for w in rows:
        gts = ", ".join(f"{g} ({w['gt_counts'][g]})" for g in w["big"]) or "none"
        lines.append(f"| {w['pair']} | {w['n']} | {w['planes']} | {w['outliers']} | {w['sigma']:.3f} | {w['z_ours']:.3f} "
                     f"| {w['z_mag']:.3f} | {w['z_ours'] / w['z_mag']:.2f} | {gts} | {len(w['hit'])} of {len(w['big'])} "
                     f"| {len(w['ghit'])} of {len(w['gbig'])} ({groups_text(w['gbig'])}) "
                     f"| {1e3 * w['t_match']:.0f} | {1e3 * w['t_ours']:.0f} | {1e3 * w['t_cv']:.0f} "
                     f"| {w['t_ours'] / w['t_cv']:.2f} |")
    zr = [w["z_ours"] / w["z_mag"] for w in rows]
    tr = [w["t_ours"] / w["t_cv"] for w in rows]
    lines += ["", f"- Zhang distance ours / MAGSAC: median {np.median(zr):.2f}, max {max(zr):.2f}; "
              f"<= 1.2 on {sum(z <= 1.2 for z in zr)} of {len(zr)} pairs.",
              f"- time ours / OpenCV: median {np.median(tr):.2f}, max {max(tr):.2f}; in-process match + estimate "
              f"under 1 s on {sum(w['t_ours'] < 1 for w in rows)} of {len(rows)} pairs.",
              f"- ground-truth planes with >= 20 matches found: {sum(len(w['hit']) for w in rows)} of "
              f"{sum(len(w['big']) for w in rows)}; groups of planes the pair cannot tell apart (see the "
              f"docstring): {sum(len(w['ghit']) for w in rows)} of {sum(len(w['gbig']) for w in rows)}.",
              f"- whole CLI process `fhgraph images bt.000.png bt.004.png`: {cli_plain:.2f} s, with `--plot`: "
              f"{cli_plot:.2f} s (median of 3)."]
    lines += ["", f"## The same matches with the plane search's rng = 0..{SEEDS - 1} (0 is the default, the table "
              "above)", "", "| pair | ours / MAGSAC per rng | median | <= 1.2 | GT planes >= 20 found per rng |",
              "|---|---|---|---|---|"]
    for w in rows:
        q = np.array([z for z, _ in w["seeds"]])
        lines.append(f"| {w['pair']} | {', '.join(f'{z:.2f}' for z in q)} | {np.median(q):.2f} | "
                     f"{int(np.sum(q <= 1.2))} of {len(q)} | {', '.join(str(h) for _, h in w['seeds'])} "
                     f"of {len(w['big'])} |")
    lines += ["", f"## All {len(MORE_PAIRS)} pairs with j - i in (1, 2, 4, 6, 8) (no timing)", "",
              "| sigma | Zhang ours / MAGSAC, median | <= 1.2 | GT planes >= 20 found | groups found |",
              "|---|---|---|---|---|"]
    for sig, v in more.items():
        zr = np.array([w["ratio"] for w in v])
        lines.append(f"| {sig}{' (the default, also of fhgraph images)' if sig == 'auto' else ''} "
                     f"| {np.median(zr):.3f} | {int(np.sum(zr <= 1.2))} of {len(zr)} "
                     f"| {sum(w['hit'] for w in v)} of {sum(w['big'] for w in v)} "
                     f"| {sum(w['ghit'] for w in v)} of {sum(w['gbig'] for w in v)} |")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
