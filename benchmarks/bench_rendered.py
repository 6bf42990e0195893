"""From two photos on pairs no parameter was tuned on: rendered rooms (``tests/rendering.py``).

Each scene: two textured walls meeting in a vertical fold and the floor between them, seen from
inside the corner by two cameras (f = 500 px, 512 x 512); camera 2 is moved by a random baseline
(direction uniform on the sphere, length 0.3-1.0 units, the fold 8 units ahead) and turned by a
random small rotation (each angle uniform in +-0.08 rad). Ground truth is exact: F from the cameras,
the plane each pixel of view 1 shows. Per scene, side by side on the same matches
(``fhgraph.match`` defaults):

* F: Zhang distance to the cameras' F (``fhgraph.metrics.zhang_distance``, 20000 samples) of
  ``fhgraph.estimate(x1, x2, None)`` at its defaults, of ``sigma="estimate"`` and of OpenCV
  MAGSAC++ (``USAC_MAGSAC``, 1 px, 0.999, 10000); ratio ours / MAGSAC;
* planes: a rendered plane with >= 20 matches is found when an estimated plane takes a plurality and
  at least half of its matches from it (as ``bench_images.py``);
* time: ``fhgraph.match`` + ``estimate`` against OpenCV's SIFT + ratio test + MAGSAC
  (``bench_images.opencv_pipeline``), wall clock in-process, one run each, after one untimed
  scene;
* covariance: NEES of the default estimate's F and e2 against the cameras' (``nees``), and of the
  pose estimated with the cameras' K (``pose_nees``): photos whose errors are those of real feature
  detection, with an exact truth.

A second, harder family (seeds 100 on, nothing tuned on it either): camera 2 turned by up to +-0.2 rad
per angle, baselines 0.1-1.0, and a free-standing textured panel (1.6 x 1.6 units, 3.5-4.5 units
ahead, turned up to 0.8 / 0.5 about its axes) in front of the walls: four planes, the panel occluding
parts of the others.

Run from the repository root: ``PYTHONPATH=. python benchmarks/bench_rendered.py [--scenes 20]``;
writes ``benchmarks/results/rendered.md`` and ``rendered.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import fhgraph  # noqa: E402
from bench_images import found_planes, opencv_pipeline  # noqa: E402
from fhgraph.geometry import left_null_vector  # noqa: E402
from fhgraph.metrics import zhang_distance  # noqa: E402
from rendering import SIZE, camera, render_planes, rotation  # noqa: E402

OUT = REPO / "benchmarks" / "results"


def room(rng, size: int = SIZE, harder: bool = False):
    """Two walls and the floor of a room corner, and the two cameras (see the module docstring): the
    walls from 6 units above the camera to 2.5 below it, the floor 2.5 below. ``size``: the images'
    side in pixels (the focal length scales with it: the same view at a higher resolution).
    ``harder``: the second family of the module docstring (larger turns and baselines from 0.1, a
    panel in front)."""
    f = 500.0 * size / SIZE
    K = np.array([[f, 0, size / 2], [0, f, size / 2], [0, 0, 1]])
    d = rng.standard_normal(3)
    baseline = d / np.linalg.norm(d) * rng.uniform(0.1 if harder else 0.3, 1.0)
    P1 = camera(K, np.eye(3), np.zeros(3))
    turn = 0.2 if harder else 0.08
    P2 = camera(K, rotation(*rng.uniform(-turn, turn, 3)), baseline)
    fold = np.array([0.0, -6.0, 8.0])
    left, right, up = np.array([-1.0, 0.0, -0.7]) * 9.0, np.array([1.0, 0.0, -0.7]) * 9.0, np.array([0.0, 8.5, 0.0])
    floor = fold + up
    planes = [(fold, left, up), (fold, right, up), (floor, 0.5 * left, 0.5 * right)]
    if harder:  # painted last: it occludes the walls (render_planes paints in order)
        c = np.array([rng.uniform(-1, 1), rng.uniform(-1.5, 0.5), 4.0 + rng.uniform(-0.5, 0.5)])
        a, b = np.array([1.6, 0.0, rng.uniform(-0.8, 0.8)]), np.array([0.0, 1.6, rng.uniform(-0.5, 0.5)])
        planes.append((c - 0.5 * a - 0.5 * b, a, b))
    return render_planes(rng, planes, P1, P2, size)


def nees(r, F_true) -> dict:
    """NEES of the default estimate's F (7 degrees of freedom: vec(F) of unit norm and the sign of
    ``r.F``, against the rank-7 ``covariance_F()``, pseudo-inverse) and of its epipole e2 (2: the
    tangent of ``gtsam.Unit3(r.e2)`` against ``covariance_e2(homogeneous=True)``), the cameras' F as
    truth: chi2_7 and chi2_2 for an honest covariance."""
    import gtsam

    Fe, Ft = r.F / np.linalg.norm(r.F), F_true / np.linalg.norm(F_true)
    Ft = Ft if np.sum(Fe * Ft) >= 0 else -Ft
    d = (Ft - Fe).ravel()
    out = {"nees_F": float(d @ np.linalg.pinv(r.covariance_F(), rcond=1e-10) @ d)}
    et = left_null_vector(F_true)
    et = et if et @ r.e2 >= 0 else -et
    v = gtsam.Unit3(r.e2).basis().T @ et
    out["nees_e2"] = float(v @ np.linalg.solve(r.covariance_e2(homogeneous=True), v))
    return out


def pose_nees(m, sc) -> dict:
    """The calibrated estimate from the same matches (``estimate(x1, x2, None, K=K)``, K from the
    cameras): NEES of its pose (5 degrees of freedom: ``Rot3`` and ``Unit3`` local coordinates of the
    cameras' pose at the estimate, against ``covariance_pose()``) and its rotation error in degrees."""
    import gtsam

    from fhgraph.geometry import essential as ess

    K = ess.intrinsics_from_camera(sc.P[0])[0]
    rk = fhgraph.estimate(m.x1, m.x2, None, K=K)
    Rt, tt, _ = ess.relative_pose(*sc.P)
    e = np.concatenate([gtsam.Rot3(rk.R).localCoordinates(gtsam.Rot3(Rt)),
                        gtsam.Unit3(rk.t).localCoordinates(gtsam.Unit3(tt))])
    return {"nees_pose": float(e @ np.linalg.solve(rk.covariance_pose(), e)),
            "rotation_deg": float(np.degrees(np.linalg.norm(e[:3])))}


def one(seed: int, harder: bool = False) -> dict:
    sc = room(np.random.default_rng(seed), harder=harder)
    with tempfile.TemporaryDirectory() as tmp:
        paths = [Path(tmp) / f"{k}.png" for k in (1, 2)]
        for p, img in zip(paths, sc.images):
            cv2.imwrite(str(p), img)
        t = time.perf_counter()
        m = fhgraph.match(*paths)
        r = fhgraph.estimate(m.x1, m.x2, None)
        t_ours = time.perf_counter() - t
        t = time.perf_counter()
        opencv_pipeline(*paths)
        t_cv = time.perf_counter() - t
    re = fhgraph.estimate(m.x1, m.x2, None, sigma="estimate")
    magsac, _ = cv2.findFundamentalMat(m.x1, m.x2, cv2.USAC_MAGSAC, 1.0, 0.999, 10000)
    z = lambda F: zhang_distance(F, sc.F, (SIZE, SIZE), samples=20000, rng=0) if F is not None else np.inf  # noqa: E731
    px = np.clip(np.rint(m.x1).astype(int), 0, SIZE - 1)
    gt = sc.plane_map[px[:, 1], px[:, 0]]
    out = {"seed": seed, "family": "harder" if harder else "rooms", "matches": int(len(m.x1)), "z_default": z(r.F), "z_estimate": z(re.F), "z_magsac": z(magsac),
           "t_ours": t_ours, "t_cv": t_cv, "status": str(r.status), **nees(r, sc.F), **pose_nees(m, sc)}
    for name, res in (("default", r), ("estimate", re)):
        big, hit = found_planes(gt, res.labels, list(res.H))
        out[f"big_{name}"], out[f"hit_{name}"], out[f"planes_{name}"] = len(big), len(hit), len(res.H)
    return out


def table(rows) -> list:
    L = ["| seed | matches | default / MAGSAC | estimate / MAGSAC | MAGSAC px | planes found (default) | "
         "planes found (estimate) | time ours / OpenCV |",
         "|---|---|---|---|---|---|---|---|"]
    for w in rows:
        L.append(f"| {w['seed']} | {w['matches']} | {w['z_default'] / w['z_magsac']:.2f} | "
                 f"{w['z_estimate'] / w['z_magsac']:.2f} | {w['z_magsac']:.3f} | {w['hit_default']} of {w['big_default']} "
                 f"({w['planes_default']} found) | {w['hit_estimate']} of {w['big_estimate']} ({w['planes_estimate']}) "
                 f"| {w['t_ours'] / w['t_cv']:.2f} |")
    L.append("")
    for name in ("default", "estimate"):
        r = np.array([w[f"z_{name}"] / w["z_magsac"] for w in rows])
        L += [f"- {name}: F ratio median {np.median(r):.3f}, geometric mean {np.exp(np.mean(np.log(r))):.3f}, "
              f"<= 1.2 on {int(np.sum(r <= 1.2))} of {len(r)}; rendered planes >= 20 matches found "
              f"{sum(w[f'hit_{name}'] for w in rows)} of {sum(w[f'big_{name}'] for w in rows)}."]
    tr = np.array([w["t_ours"] / w["t_cv"] for w in rows])
    L.append(f"- time (default) / OpenCV: median {np.median(tr):.2f}, max {tr.max():.2f}.")
    if all("nees_F" in w for w in rows):
        f, e = np.array([w["nees_F"] for w in rows]), np.array([w["nees_e2"] for w in rows])
        L.append(f"- covariance of the default estimate against the cameras' F: NEES of F median {np.median(f):.2f}, "
                 f"mean {f.mean():.2f} (chi2_7: 6.35, 7), above the 99% bound (18.48) on {int(np.sum(f > 18.48))} of "
                 f"{len(f)}; of e2 median {np.median(e):.2f}, mean {e.mean():.2f} (chi2_2: 1.39, 2), above 9.21 on "
                 f"{int(np.sum(e > 9.21))}.")
    if all("nees_pose" in w for w in rows):
        q = np.array([w["nees_pose"] for w in rows])
        L.append(f"- with K (`estimate(x1, x2, None, K=K)`): rotation error median "
                 f"{np.median([w['rotation_deg'] for w in rows]):.4f} deg; NEES of the pose median {np.median(q):.2f}, "
                 f"mean {q.mean():.2f} (chi2_5: 4.35, 5), above the 99% bound (15.09) on {int(np.sum(q > 15.09))} of {len(q)}.")
    return L


def markdown(rows) -> str:
    L = ["# Rendered rooms: two walls and the floor, from two photos", "",
         "Written by `benchmarks/bench_rendered.py` (its docstring says what is measured); scenes no parameter was "
         "tuned on. Ratio = Zhang distance to the cameras' F, ours over MAGSAC++'s on the same matches.", ""]
    L += table([w for w in rows if w.get("family", "rooms") == "rooms"])
    harder = [w for w in rows if w.get("family") == "harder"]
    if harder:
        L += ["", "## Harder: turns up to 0.2 rad, baselines from 0.1, a panel in front (four planes, occlusion)", ""]
        L += table(harder)
    return "\n".join(L) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", type=int, default=20, help="number of random scenes (default 20)")
    args = ap.parse_args(argv)
    one(0)  # first calls (OpenCV's SIFT, imports, caches) out of the timings
    rows = []
    for seed in range(args.scenes):
        rows.append(one(seed))
        print(rows[-1], flush=True)
    for seed in range(100, 100 + args.scenes):
        rows.append(one(seed, harder=True))
        print(rows[-1], flush=True)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "rendered.json").write_text(json.dumps(rows, indent=1))
    (OUT / "rendered.md").write_text(markdown(rows))
    print(markdown(rows))


if __name__ == "__main__":
    main()
