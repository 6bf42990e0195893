"""Calibrated cameras (issue 17): pose and plane-normal accuracy on real sequences, covariance Monte Carlo.

Writes ``benchmarks/results/calibrated.md`` (and ``calibrated.json``).

1. **Real sequences** (the bundled Corridor, ``/work/shared/data/vgg_wadham_college``,
   ``vgg_merton_college_2``): every pair of views sharing at least 20 tracks. Intrinsics from each
   P by RQ decomposition (:func:`fhgraph.geometry.essential.intrinsics_from_camera`), the true
   relative pose from the two cameras, their signs such that the 3D points are in front (the
   Corridor's reconstruction is mirrored: det of its P's left 3x3 is negative with the points in front). Plane labels as :mod:`fhgraph.evaluation` makes them: 3D RANSAC
   on the sequence's points (``plane_labels_from_points3d`` at ``default_plane_threshold``), each
   pair's labels verified by their homography at 0.5 px (level 0.99) and planes with fewer than 8
   points dropped. On the same matches:

   * "joint": ``fhgraph.estimate(x1, x2, labels, K1=, K2=, sigma=0.5)`` (R, t, n_k jointly);
   * "joint_relief": the same with ``relief="estimate"`` (each plane's relief estimated);
   * "separate": ``method="separate"`` with K (E alone, each H_k decomposed nearest to its R, t);
   * "opencv": ``cv2.findEssentialMat`` (RANSAC, 0.999, 1 px) + ``cv2.recoverPose`` on calibrated
     coordinates K^-1 x (the corridor's K has a skew, which OpenCV's camera matrix ignores);
   * "poselib": ``poselib.refine_relative_pose`` (least squares, ``loss_type="TRIVIAL"``) of all
     matches from OpenCV's pose, calibrated coordinates, identity cameras.

   Errors: rotation angle of R_est^T R_true and angle between t_est and t_true (degrees), median over
   pairs; ratio = joint median / other median (<= 1: no worse). Plane normals: angle between the
   estimated n_k and the normal of the plane fitted (``plane_fit``) to the plane's 3D points, in
   camera 1's frame, degrees, median over (pair, plane); "cv2 oracle" = the best of
   ``cv2.decomposeHomographyMat``'s solutions for the DLT H_k of the same points (chosen with the truth).

   **Truth check** (``_truth_check``): the NEES of the separate pose against the cameras' pose at the
   matches' own noise level (5 expected when the cameras are independent of the matches; Wadham's and
   Merton II's cameras are the sequences' own reconstruction from the same corners, and come out below), and the
   joint-minus-PoseLib rotation error in units of the predicted rotation standard deviation.

   **Linked**: the same pairs and labels in one ``fhgraph.ViewGraph(K=...)`` (K of each view from its P),
   ``relief`` 0.0 and "estimate", ``links`` (), ("homography",), ("pose",) and both: median rotation and
   t-direction errors over the pairs.

   **Raw matches with K** (``raw_with_K``): ``fhgraph.estimate(x1, x2, None, K1=, K2=)`` (the defaults, and
   ``relief="estimate"``) on the Corridor's SIFT pairs (``fhgraph.match``, the 34 pairs with j - i in 1, 2, 4,
   6, 8) and on the three sequences' corner tracks (pairs sharing >= 30) with 30% wrong matches added
   (uniform in the points' bounding box, seeded by the pair), against OpenCV's ``findEssentialMat`` +
   ``recoverPose``, PoseLib's refinement of OpenCV's pose on OpenCV's inliers, and PoseLib's own robust
   ``estimate_relative_pose`` (LO-RANSAC, 1 px); median errors over the pairs, and how many pairs each
   method failed on (an exception or no pose). Also on the 20 rendered rooms of ``bench_rendered.py`` and its
   20 harder ones (turns up to 0.2 rad, a panel in front; exact cameras, independent of the matches).

2. **Monte Carlo covariance** (synthetic: ``simulate(2, sigma=1)``, fixed scene, ``--draws`` noise
   draws): the predicted covariance (``covariance_pose()`` 5x5, ``covariance_normal(k)``) at the
   noise-free points against the spread of the estimates around the truth: trace ratio (empirical /
   predicted) and mean NEES (5 for the pose, 3 per normal); within 20 % passes.

Run: ``PYTHONPATH=$PWD python benchmarks/bench_calibrated.py [--draws 400]``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2
import gtsam
import numpy as np
import poselib

import fhgraph
from fhgraph.datasets import corridor, load_vgg, plane_labels_from_points3d
from fhgraph.datasets.planes3d import plane_fit
from fhgraph.evaluation import default_plane_threshold
from fhgraph.geometry import dlt_homography, sampson_F
from fhgraph.geometry import essential as ess
from fhgraph.simulate import simulate
from fhgraph.verify import verify_labels

OUT = Path(__file__).resolve().parent / "results"
DATA = Path("/work/shared/data")
SIGMA = 0.5


def _calibrated(K, x):
    return (np.column_stack([x, np.ones(len(x))]) @ np.linalg.inv(K).T)[:, :2]


def _opencv(m1, m2, f):
    E, mask = cv2.findEssentialMat(m1, m2, np.eye(3), cv2.RANSAC, 0.999, 1.0 / f)
    if E is None:
        return None
    E = E[:3]
    _, R, t, _ = cv2.recoverPose(E, m1, m2, np.eye(3), mask=mask.copy())
    return R, t.ravel()


def _poselib(m1, m2, R0, t0):
    cam = {"model": "PINHOLE", "width": 2, "height": 2, "params": [1.0, 1.0, 0.0, 0.0]}
    pose = poselib.CameraPose()
    pose.R = R0
    pose.t = t0
    out, _ = poselib.refine_relative_pose(m1, m2, pose, cam, cam, {"loss_type": "TRIVIAL", "max_iterations": 100})
    return out.R, out.t / np.linalg.norm(out.t)


def _poselib_ransac(m1, m2, f):
    """PoseLib's own robust relative pose (LO-RANSAC, MSAC score, then its refinement on the inliers) on
    calibrated coordinates, identity cameras, inlier bound 1 px over the focal length f."""
    cam = {"model": "PINHOLE", "width": 2, "height": 2, "params": [1.0, 1.0, 0.0, 0.0]}
    pose, _ = poselib.estimate_relative_pose(m1, m2, cam, cam, {"max_epipolar_error": 1.0 / f}, {})
    return pose.R, pose.t / np.linalg.norm(pose.t)


def _errors(R, t, Rt, tt):
    return ess.rotation_angle_deg(R, Rt), (np.nan if t is None else ess.angle_deg(t, tt))


def _truth_check(rs, x1, x2, Rt, tt) -> dict:
    """How independent the sequence's cameras are of these matches: the NEES of the separate (point-only)
    pose against the cameras' pose, with its covariance at the noise of the matches (s^2 = sum of the
    Sampson errors (14) under its F over N - 5); about 5 (the pose's dimension) when the cameras are an
    independent truth, below 5 when they were fitted to the same corners (a reconstruction of the sequence
    from them: the point-only estimate then agrees with them better than its own uncertainty allows). Also its
    rotation error over the predicted rotation standard deviation."""
    s2 = float(np.sum(sampson_F(rs.F, x1, x2))) / (len(x1) - 5)
    V = rs.covariance_pose() * s2 / SIGMA**2
    e = np.concatenate([gtsam.Rot3(Rt).localCoordinates(gtsam.Rot3(rs.R)),
                        gtsam.Unit3(tt).localCoordinates(gtsam.Unit3(rs.t))])
    return {"nees": float(e @ np.linalg.solve(V, e)),
            "rotation_sd_deg": float(np.degrees(np.sqrt(np.trace(V[:3, :3])))), "noise_px": float(np.sqrt(s2))}


def run_sequence(seq, min_points=20):
    X = seq.points3d
    glob = plane_labels_from_points3d(X, threshold=default_plane_threshold(X), rng=0)
    fits = {k: plane_fit(X[glob == k]) for k in np.unique(glob[glob >= 0])}
    rows, normals, used = [], [], []
    for i in range(seq.n_views):
        for j in range(i + 1, seq.n_views):
            x1, x2, tr = seq.pair(i, j)
            if len(tr) < min_points:
                continue
            labels, _ = verify_labels(x1, x2, glob[tr].copy(), sigma=SIGMA, level=0.99)
            for k in np.unique(labels[labels >= 0]):
                if np.sum(labels == k) < 8:
                    labels[labels == k] = -1
            K1, R1, t1 = ess.intrinsics_from_camera(seq.P[i], X[tr])
            K2, _, _ = ess.intrinsics_from_camera(seq.P[j], X[tr])
            Rt, tt, _ = ess.relative_pose(seq.P[i], seq.P[j], X[tr])
            used.append((i, j, x1, x2, labels, Rt, tt))
            rec = {"pair": [i, j], "points": int(len(tr)), "planes": int(len(np.unique(labels[labels >= 0])))}
            t0 = time.perf_counter()
            r = fhgraph.estimate(x1, x2, labels, K1=K1, K2=K2, sigma=SIGMA)
            rec["time_joint"] = time.perf_counter() - t0
            rec["status"] = str(r.status)
            rec["joint"] = _errors(r.R, r.t, Rt, tt)
            rr = fhgraph.estimate(x1, x2, labels, K1=K1, K2=K2, sigma=SIGMA, relief="estimate")
            rec["joint_relief"] = _errors(rr.R, rr.t, Rt, tt)
            rs = fhgraph.estimate(x1, x2, labels, K1=K1, K2=K2, sigma=SIGMA, method="separate")
            rec["separate"] = _errors(rs.R, rs.t, Rt, tt)
            rec["truth_check"] = _truth_check(rs, x1, x2, Rt, tt)
            m1, m2 = _calibrated(K1, x1), _calibrated(K2, x2)
            cvp = _opencv(m1, m2, 0.5 * (K1[0, 0] + K2[0, 0]))
            rec["opencv"] = _errors(*cvp, Rt, tt)
            rec["poselib"] = _errors(*_poselib(m1, m2, *cvp), Rt, tt)
            rows.append(rec)
            for k in sorted(r.n):
                m = labels == k
                truth = R1 @ fits[k][:3]  # plane normal in camera 1's frame
                H = dlt_homography(x1[m], x2[m])
                M = np.linalg.inv(K2) @ H @ K1
                _, _, _, Ns = cv2.decomposeHomographyMat(M / np.linalg.svd(M, compute_uv=False)[1], np.eye(3))
                normals.append({"pair": [i, j], "plane": int(k), "points": int(m.sum()),
                                "joint": ess.angle_deg(r.n[k], truth, signed=False),
                                "separate": ess.angle_deg(rs.n[k], truth, signed=False),
                                "cv2_oracle": min(ess.angle_deg(N.ravel(), truth, signed=False) for N in Ns)})
    return rows, normals, used


#: the link configurations of the calibrated ViewGraph (section "Linked")
LINKS = {"independent": (), "homography": ("homography",), "pose": ("pose",), "homography + pose": ("homography", "pose")}


def linked(seq, used) -> dict:
    """Every pair of ``run_sequence`` (its labels) in one calibrated ViewGraph (K of each view from its P),
    paper's planes and relief="estimate", each link configuration: median rotation / t-direction errors."""
    X = seq.points3d
    K = {v: ess.intrinsics_from_camera(seq.P[v], X)[0] for v in range(seq.n_views)}
    out = {}
    for relief in (0.0, "estimate"):
        g = fhgraph.ViewGraph(sigma=SIGMA, K=K, relief=relief)
        truth = {}
        for i, j, x1, x2, labels, Rt, tt in used:
            g.add_pair(i, j, x1, x2, labels)
            truth[(i, j)] = (Rt, tt)
        for name, links in LINKS.items():
            t0 = time.perf_counter()
            res = g.optimize(links=links)
            er = [_errors(r.R, r.t, *truth[p]) for p, r in res.pairs.items()]
            out[f"{name}, relief={relief}"] = {"rotation": float(np.median([e[0] for e in er])),
                                               "t": float(np.median([e[1] for e in er])), "status": str(res.status),
                                               "links": res.links, "flagged": len(res.flagged),
                                               "seconds": time.perf_counter() - t0}
    return out


#: the frame pairs of the Corridor's SIFT matches (those of ``bench_images.py``'s 34-pair table)
SIFT_PAIRS = [(i, j) for i in range(11) for j in range(i + 1, 11) if j - i in (1, 2, 4, 6, 8)]
RAW_METHODS = ("ours", "ours_relief", "opencv", "opencv_poselib", "poselib_ransac")


def _raw_pair(x1, x2, K1, K2, Rt, tt) -> dict:
    """Pose errors of every RAW_METHODS entry on raw matches (wrong ones included); None where it failed."""
    out = {}
    for key, relief in (("ours", 0.0), ("ours_relief", "estimate")):
        try:
            r = fhgraph.estimate(x1, x2, None, K1=K1, K2=K2, relief=relief)
            out[key] = _errors(r.R, r.t, Rt, tt)
        except (ValueError, fhgraph.DegenerateError) as exc:
            out[key] = None
            print(f"  {key} failed: {type(exc).__name__}: {str(exc)[:100]}", flush=True)
    m1, m2 = _calibrated(K1, x1), _calibrated(K2, x2)
    f = 0.5 * (K1[0, 0] + K2[0, 0])
    E, mask = cv2.findEssentialMat(m1, m2, np.eye(3), cv2.RANSAC, 0.999, 1.0 / f)
    if E is None:
        out["opencv"] = out["opencv_poselib"] = None
    else:
        _, R, t, mask = cv2.recoverPose(E[:3], m1, m2, np.eye(3), mask=mask.copy())
        out["opencv"] = _errors(R, t.ravel(), Rt, tt)
        keep = mask.ravel() > 0
        out["opencv_poselib"] = _errors(*_poselib(m1[keep], m2[keep], R, t.ravel()), Rt, tt)
    out["poselib_ransac"] = _errors(*_poselib_ransac(m1, m2, f), Rt, tt)
    return out


def rendered_rooms(scenes: int = 20, harder: bool = False) -> list:
    """``_raw_pair`` on the SIFT matches of ``bench_rendered.py``'s rendered rooms (seeds 0..scenes-1, or its
    harder family, seeds 100.., with ``harder``; exact cameras, f = 500 px, independent of the matches)."""
    import tempfile

    import bench_rendered as br  # puts tests/ (the renderer) on the path

    rows = []
    K = np.array([[500.0, 0.0, br.SIZE / 2], [0.0, 500.0, br.SIZE / 2], [0.0, 0.0, 1.0]])
    for seed in range(100 if harder else 0, (100 if harder else 0) + scenes):
        sc = br.room(np.random.default_rng(seed), harder=harder)
        with tempfile.TemporaryDirectory() as tmp:
            paths = [Path(tmp) / f"{k}.png" for k in (1, 2)]
            for p, img in zip(paths, sc.images):
                cv2.imwrite(str(p), img)
            m = fhgraph.match(*paths)
        Rt, tt, _ = ess.relative_pose(*sc.P)
        rows.append(_raw_pair(m.x1, m.x2, K, K, Rt, tt))
    return rows


def raw_with_K() -> dict:
    """Raw matches with known intrinsics (``estimate(x1, x2, None, K1=, K2=)``): the Corridor's SIFT pairs
    and the three sequences' corner tracks with 30% wrong matches (uniform in the points' bounding box, as
    ``bench_raw_real.py``); pose errors per method, median over pairs, and failures."""
    sets = {}
    seq = corridor()
    rows = []
    for i, j in SIFT_PAIRS:
        m = fhgraph.match(seq.image_paths[i], seq.image_paths[j])
        K1 = ess.intrinsics_from_camera(seq.P[i], seq.points3d)[0]
        K2 = ess.intrinsics_from_camera(seq.P[j], seq.points3d)[0]
        Rt, tt, _ = ess.relative_pose(seq.P[i], seq.P[j], seq.points3d)
        rows.append(_raw_pair(m.x1, m.x2, K1, K2, Rt, tt))
    sets["corridor SIFT"] = rows
    for name in ("corridor", "vgg_wadham_college", "vgg_merton_college_2"):
        if name != "corridor" and not (DATA / name).exists():
            continue
        s = seq if name == "corridor" else load_vgg(DATA / name)
        rows = []
        for i in range(s.n_views):
            for j in range(i + 1, s.n_views):
                both = (s.tracks[:, i] >= 0) & (s.tracks[:, j] >= 0)
                if both.sum() < 30:
                    continue
                x1, x2, X = s.corners[i][s.tracks[both, i]], s.corners[j][s.tracks[both, j]], s.points3d[both]
                lo, hi = np.minimum(x1.min(0), x2.min(0)), np.maximum(x1.max(0), x2.max(0))
                g = np.random.default_rng(100 * i + j)
                n = int(round(0.3 / 0.7 * len(x1)))
                x1 = np.vstack([x1, g.uniform(lo, hi, (n, 2))])
                x2 = np.vstack([x2, g.uniform(lo, hi, (n, 2))])
                K1, K2 = ess.intrinsics_from_camera(s.P[i], X)[0], ess.intrinsics_from_camera(s.P[j], X)[0]
                Rt, tt, _ = ess.relative_pose(s.P[i], s.P[j], X)
                rows.append(_raw_pair(x1, x2, K1, K2, Rt, tt))
        sets[f"{name} tracks + 30% wrong"] = rows
    sets["rendered rooms"] = rendered_rooms()
    sets["rendered rooms, harder"] = rendered_rooms(harder=True)
    out = {}
    for key, rows in sets.items():
        out[key] = {"pairs": len(rows)}
        for m in RAW_METHODS:
            ok = [r[m] for r in rows if r[m] is not None]
            out[key][m] = {"failed": len(rows) - len(ok),
                           "rotation": float(np.nanmedian([e[0] for e in ok])) if ok else None,
                           "t": float(np.nanmedian([e[1] for e in ok])) if ok else None,
                           "over_1deg": int(sum(e[0] > 1.0 for e in ok))}
    return out


def summarize(name, rows, normals):
    med = {}
    for m in ("joint", "joint_relief", "separate", "opencv", "poselib"):
        med[m] = (float(np.nanmedian([r[m][0] for r in rows])), float(np.nanmedian([r[m][1] for r in rows])))
    nmed = {m: float(np.median([n[m] for n in normals])) if normals else None
            for m in ("joint", "separate", "cv2_oracle")}
    tc = [r["truth_check"] for r in rows]
    nees = [c["nees"] for c in tc]
    truth = {"nees_median": float(np.median(nees)), "nees_mean": float(np.mean(nees)),
             "rotation_sd_median": float(np.median([c["rotation_sd_deg"] for c in tc])),
             "joint_relief_minus_poselib_in_sd": float(np.median([(r["joint_relief"][0] - r["poselib"][0])
                                                                  / c["rotation_sd_deg"] for r, c in zip(rows, tc)]))}
    return {"sequence": name, "pairs": len(rows), "plane_instances": len(normals), "median": med, "truth_check": truth,
            "normal_median": nmed, "statuses": sorted({r["status"] for r in rows}),
            "rotation_only_pairs": sum(r["status"] == "rotation_only" for r in rows)}


def monte_carlo(draws, seed=21):
    sc = simulate(2, sigma=1.0, rng=seed)
    K1, R1, t1 = ess.intrinsics_from_camera(sc.P1)
    K2, _, _ = ess.intrinsics_from_camera(sc.P2)
    R, t, b = ess.relative_pose(sc.P1, sc.P2)
    ntrue = {k: R1 @ pi[:3] / (pi[:3] @ R1.T @ t1 - pi[3]) * b for k, pi in sc.planes.items()}
    r0 = fhgraph.estimate(sc.x1_true, sc.x2_true, sc.labels, K1=K1, K2=K2, sigma=1.0)
    P = r0.covariance_pose()
    Pn = {k: r0.covariance_normal(k) for k in ntrue}
    rng = np.random.default_rng(seed)
    ep, en = [], {k: [] for k in ntrue}
    for _ in range(draws):
        s = sc.with_noise(1.0, rng)
        r = fhgraph.estimate(s.x1, s.x2, s.labels, K1=K1, K2=K2, sigma=1.0)
        ep.append(np.concatenate([gtsam.Rot3(R).localCoordinates(gtsam.Rot3(r.R)),
                                  gtsam.Unit3(t).localCoordinates(gtsam.Unit3(r.t))]))
        for k in ntrue:
            en[k].append(r.n[k] - ntrue[k])
    ep = np.array(ep)
    out = {"draws": draws, "pose": {"trace_ratio": float(np.trace(ep.T @ ep / draws) / np.trace(P)),
                                    "nees": float(np.mean(np.einsum("ni,ij,nj->n", ep, np.linalg.inv(P), ep))),
                                    "nees_expected": 5}}
    for k, e in en.items():
        e = np.array(e)
        out[f"n[{k}]"] = {"trace_ratio": float(np.trace(e.T @ e / draws) / np.trace(Pn[k])),
                          "nees": float(np.mean(np.einsum("ni,ij,nj->n", e, np.linalg.inv(Pn[k]), e))),
                          "nees_expected": 3}
    return out


def _md(summaries, mc, raw=None) -> str:
    L = ["# Calibrated cameras: pose and plane normals (issue 17)", "",
         "Written by `benchmarks/bench_calibrated.py` (see its docstring for the protocol). Angles in degrees, "
         "medians over pairs; ratio = joint / other (<= 1 means the joint calibrated estimate is no worse).", "",
         "## Pose", "",
         "| sequence | pairs | method | rotation err | t-direction err | ratio R (joint/this) | ratio t (joint/this) |",
         "|---|---|---|---|---|---|---|"]
    for s in summaries:
        j = s["median"]["joint"]
        for m in ("joint", "joint_relief", "separate", "opencv", "poselib"):
            v = s["median"][m]
            L.append(f"| {s['sequence']} | {s['pairs']} | {m} | {v[0]:.4f} | {v[1]:.4f} | {j[0] / v[0]:.3f} | "
                     f"{j[1] / v[1]:.3f} |")
    L += ["", "### How independent is the truth? (`_truth_check`)", "",
          "NEES of the separate (point-only) pose against the cameras' pose, its covariance at the noise of the "
          "matches: about 5 when the cameras are independent of the matches and exact. The cameras of Wadham and "
          "Merton II are the sequences' own 3D reconstruction (their README-3D), from the same corners "
          "(reprojection RMS 0.19 and 0.22 px, the corner noise): a point-only estimate, which fits those corners "
          "with the reconstruction's model, agrees with them better than its own uncertainty allows (NEES below "
          "5), so these two rows measure agreement with that reconstruction more than accuracy, and they favour "
          "point-only methods. The Corridor's cameras miss its corners by 0.55 px RMS: far beyond the noise (NEES "
          "in the thousands; every method's t-direction error is about 2 degrees). Last column: median over pairs "
          "of (joint_relief rotation error - PoseLib rotation error) / the predicted rotation s.d. of the pair.", "",
          "| sequence | NEES median | NEES mean | predicted rotation s.d., median deg "
          "| (joint_relief - poselib) / s.d. |",
          "|---|---|---|---|---|"]
    for s in summaries:
        c = s["truth_check"]
        L.append(f"| {s['sequence']} | {c['nees_median']:.2f} | {c['nees_mean']:.2f} | {c['rotation_sd_median']:.4f} | "
                 f"{c['joint_relief_minus_poselib_in_sd']:+.3f} |")
    L += ["", "## Linked: every pair of a sequence in one calibrated `ViewGraph(K=...)`", "",
          "The same pairs and labels; `links` chain them around the triplets of views: homography composition "
          "and/or relative-pose composition (R_ik = R_jk R_ij, t_ik in the plane of R_jk t_ij and t_jk). This uses "
          "the sequence, not two views alone: the PoseLib and OpenCV rows above are two-view baselines.", "",
          "| sequence | links | relief | rotation err | t-direction err | poselib rotation | poselib t | links (H, pose) | s |",
          "|---|---|---|---|---|---|---|---|---|"]
    for s in summaries:
        pl = s["median"]["poselib"]
        for key, v in s.get("linked", {}).items():
            name, relief = key.rsplit(", relief=", 1)
            L.append(f"| {s['sequence']} | {name} | {relief} | {v['rotation']:.4f} | {v['t']:.4f} | {pl[0]:.4f} | "
                     f"{pl[1]:.4f} | {v['links']['homography']}, {v['links']['pose']} | {v['seconds']:.1f} |")
    if raw:
        L += ["", "## Raw matches with K (`estimate(x1, x2, None, K1=, K2=)`)", "",
              "Wrong matches included, labels detected (`raw_with_K`). ours: the defaults; ours_relief: "
              "relief=\"estimate\"; opencv: `findEssentialMat` (RANSAC, 0.999, 1 px) + `recoverPose`; "
              "opencv_poselib: PoseLib's `refine_relative_pose` on OpenCV's inliers from its pose; poselib_ransac: "
              "PoseLib's `estimate_relative_pose` (its LO-RANSAC, 1 px). Median rotation / t-direction error "
              "(degrees) over the pairs each method did not fail on; failed: raised or gave no pose; > 1 deg: pairs "
              "whose rotation error exceeds 1 degree.", "",
              "| matches | pairs | " + " | ".join(RAW_METHODS) + " | failed (" + ", ".join(RAW_METHODS)
              + ") | > 1 deg |",
              "|---|---|" + "---|" * (len(RAW_METHODS) + 2)]
        for key, v in raw.items():
            cells = [f"{v[m]['rotation']:.4f} / {v[m]['t']:.4f}" if v[m]["rotation"] is not None else "-"
                     for m in RAW_METHODS]
            L.append(f"| {key} | {v['pairs']} | " + " | ".join(cells) + " | "
                     + ", ".join(str(v[m]["failed"]) for m in RAW_METHODS) + " | "
                     + ", ".join(str(v[m]["over_1deg"]) for m in RAW_METHODS) + " |")
    L += ["", "Statuses seen: " + "; ".join(f"{s['sequence']}: {', '.join(s['statuses'])} "
                                           f"({s['rotation_only_pairs']} rotation-only)" for s in summaries), "",
          "## Plane normals (angle to the normal of the 3D plane fit, camera 1's frame)", "",
          "| sequence | (pair, plane) | joint | separate (E + each H decomposed) | cv2 decomposeHomographyMat oracle-best | ratio joint/oracle |",
          "|---|---|---|---|---|---|"]
    for s in summaries:
        n = s["normal_median"]
        if n["joint"] is None:
            continue
        L.append(f"| {s['sequence']} | {s['plane_instances']} | {n['joint']:.3f} | {n['separate']:.3f} | "
                 f"{n['cv2_oracle']:.3f} | {n['joint'] / n['cv2_oracle']:.3f} |")
    L += ["", f"## Monte Carlo covariance ({mc['draws']} draws, simulate(2, sigma=1), seed 21)", "",
          "| quantity | trace ratio (empirical / predicted) | mean NEES | expected NEES |", "|---|---|---|---|"]
    for k, v in mc.items():
        if isinstance(v, dict):
            L.append(f"| {k} | {v['trace_ratio']:.3f} | {v['nees']:.3f} | {v['nees_expected']} |")
    return "\n".join(L) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=400)
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args(argv)
    seqs = [("corridor", corridor())]
    for name in ("vgg_wadham_college", "vgg_merton_college_2"):
        if (DATA / name).exists():
            seqs.append((name, load_vgg(DATA / name)))
    summaries, detail = [], {}
    for name, seq in seqs:
        rows, normals, used = run_sequence(seq)
        summaries.append(summarize(name, rows, normals))
        summaries[-1]["linked"] = linked(seq, used)
        detail[name] = {"pairs": rows, "normals": normals}
    raw = raw_with_K()
    mc = monte_carlo(a.draws)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "calibrated.md").write_text(_md(summaries, mc, raw))
    (a.out / "calibrated.json").write_text(json.dumps({"summaries": summaries, "monte_carlo": mc, "raw_with_K": raw,
                                                       "detail": detail}, indent=1))
    print(_md(summaries, mc, raw))


if __name__ == "__main__":
    main()
