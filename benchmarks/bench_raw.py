"""Raw matches (``fhgraph.estimate(x1, x2, None)``): time per stage, the curve up to 10^5 matches, the
default sigma, and the F against OpenCV MAGSAC++ (issues 14 and 15).

1. **Stages** on the 19 AdelaideRMF-H scenes (``bench_adelaide.load_scene``) at the default settings:
   the functions that ``fhgraph.api`` calls are wrapped with timers (wall ``perf_counter`` and CPU
   ``process_time``; OpenBLAS pinned to 1 thread, so CPU time is what one idle core would take; the
   machine is shared, so wall time is noisy): robust_sigma (the noise level), robust_F, detect_planes
   (sequential search + energy labelling), verify_labels, estimate_labelled (the refinements), the
   re-assignment (energy_assignment, assignment_scores, plane_tolerances, neighbour_graph); "other"
   is the rest. Mean per scene over ``--runs`` runs (rng = run).
2. **500 matches**: synthetic scenes of 500 matches (3 planes and off-plane points, 30% wrong matches
   uniform in the image), median time of ``estimate(None)`` over 8 scenes, of ``estimate`` with
   the true labels (the labelled path) on the same correct matches, of ``estimate(None,
   planes=False)`` (F alone) and of OpenCV's MAGSAC++ F on the same matches.
3. **Max-flow backends**: every AdelaideRMF-H scene and the 8 synthetic scenes of 2 with the alpha-expansion moves cut by PyMaxflow
   (Boykov-Kolmogorov, the default) and by scipy's ``maximum_flow`` (Dinic): labels and F compared
   exactly; total time of each.
4. **Scale**: ``simulate(3, points_per_plane=m, off_plane_points=m, rng=0)`` for N = 4 m from 500 to
   10^5, each in its own subprocess (a crash would show as its return code): wall and CPU time, peak
   resident memory (``ru_maxrss``), planes found, F error (``fhgraph.metrics.epipolar_error`` against
   the true points).
5. **Default sigma** on AdelaideRMF-H (one run, rng 0): misclassification (``bench_adelaide``'s
   protocol) and the median Sampson distance of the hand-labelled inliers under F, for sigma = 1,
   "estimate" and "auto" (the default), with OpenCV MAGSAC++ (2.576 px bound, 0.999, 10000) for F.
6. **F on synthetic scenes** with 30/40/50/70% wrong matches (3 planes x 50 + 50 off-plane points,
   sigma 1, 30 seeds): median epipolar error (18) of ``estimate(None)`` (default), of
   ``estimate(None, planes=False)``, of MAGSAC++ (2.576 px) and of ``estimate`` with the true labels on
   the correct matches.

Run from the repository root: ``PYTHONPATH=. python benchmarks/bench_raw.py [--quick]``; writes
``benchmarks/results/raw.md`` and ``raw.json``.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
for p in (str(REPO), str(REPO / "benchmarks")):
    if p not in sys.path:
        sys.path.insert(0, p)

import cv2  # noqa: E402

import bench_adelaide as ba  # noqa: E402
import fhgraph  # noqa: E402
import fhgraph.api as api  # noqa: E402
from fhgraph.detection import labelling  # noqa: E402
from fhgraph.geometry import sampson_F  # noqa: E402
from fhgraph.metrics import epipolar_error  # noqa: E402
from fhgraph.simulate import simulate  # noqa: E402

STAGES = {
    "robust_sigma": "noise level",
    "robust_F": "robust F",
    "detect_planes": "plane search",
    "verify_labels": "verify",
    "estimate_labelled": "refinement",
    "energy_assignment": "re-assignment",
    "assignment_scores": "re-assignment",
    "plane_tolerances": "re-assignment",
    "neighbour_graph": "re-assignment",
}


def timed_stages():
    """Wrap the functions fhgraph.api calls; returns (totals dict stage -> [wall, cpu], restore)."""
    totals: dict = {}
    saved = {name: getattr(api, name) for name in STAGES}

    def wrap(name, fn):
        @functools.wraps(fn)
        def inner(*a, **k):
            w, c = time.perf_counter(), time.process_time()
            try:
                return fn(*a, **k)
            finally:
                t = totals.setdefault(STAGES[name], [0.0, 0.0])
                t[0] += time.perf_counter() - w
                t[1] += time.process_time() - c
        return inner

    for name, fn in saved.items():
        setattr(api, name, wrap(name, fn))

    def restore():
        for name, fn in saved.items():
            setattr(api, name, fn)
    return totals, restore


def stages(data, runs):
    totals, restore = timed_stages()
    wall = cpu = 0.0
    per_scene = {}
    try:
        for run in range(runs):
            for name, (x1, x2, _) in data.items():
                w, c = time.perf_counter(), time.process_time()
                fhgraph.estimate(x1, x2, None, rng=run)
                dw, dc = time.perf_counter() - w, time.process_time() - c
                wall, cpu = wall + dw, cpu + dc
                per_scene.setdefault(name, []).append(dc)
    finally:
        restore()
    n = runs * len(data)
    out = {k: {"wall_ms": 1e3 * v[0] / n, "cpu_ms": 1e3 * v[1] / n} for k, v in totals.items()}
    out["other"] = {"wall_ms": 1e3 * wall / n - sum(v["wall_ms"] for v in out.values()),
                    "cpu_ms": 1e3 * cpu / n - sum(v["cpu_ms"] for v in out.values())}
    return {"stages": out, "total_wall_ms": 1e3 * wall / n, "total_cpu_ms": 1e3 * cpu / n,
            "per_scene_cpu_ms": {k: 1e3 * float(np.mean(v)) for k, v in per_scene.items()}}


def contaminated(seed, wrong, n_good=200, sigma=1.0):
    per = n_good // 4
    sc = simulate(3, sigma=sigma, points_per_plane=per, off_plane_points=n_good - 3 * per, rng=seed)
    rng = np.random.default_rng(1000 + seed)
    no = int(round(wrong / (1 - wrong) * len(sc.x1)))
    x1 = np.vstack([sc.x1, rng.uniform(-256, 256, (no, 2))])
    x2 = np.vstack([sc.x2, rng.uniform(-256, 256, (no, 2))])
    return sc, x1, x2


def five_hundred(seeds=8):
    auto_w, auto_c, lab_c, f_c, cv_c = [], [], [], [], []
    for seed in range(seeds):
        sc, x1, x2 = contaminated(seed, 0.3, n_good=350)
        w, c = time.perf_counter(), time.process_time()
        fhgraph.estimate(x1, x2, None)
        auto_w.append(time.perf_counter() - w)
        auto_c.append(time.process_time() - c)
        c = time.process_time()
        fhgraph.estimate(sc.x1, sc.x2, sc.labels)
        lab_c.append(time.process_time() - c)
        c = time.process_time()
        fhgraph.estimate(x1, x2, None, planes=False)
        f_c.append(time.process_time() - c)
        c = time.process_time()
        cv2.findFundamentalMat(x1, x2, cv2.USAC_MAGSAC, 1.0, 0.999, 10000)
        cv_c.append(time.process_time() - c)
    return {"n": int(len(x1)), "auto_median_wall_ms": 1e3 * float(np.median(auto_w)),
            "auto_median_cpu_ms": 1e3 * float(np.median(auto_c)),
            "labelled_median_cpu_ms": 1e3 * float(np.median(lab_c)),
            "planes_false_median_cpu_ms": 1e3 * float(np.median(f_c)),
            "magsac_median_cpu_ms": 1e3 * float(np.median(cv_c)), "seeds": seeds}


def backends(data, seeds=8):
    orig = labelling.MOVE_BACKEND
    same, times = 0, {"bk": 0.0, "scipy": 0.0}
    scenes = [(x1, x2) for x1, x2, _ in data.values()]
    scenes += [contaminated(seed, 0.3, n_good=350)[1:] for seed in range(seeds)]
    try:
        for x1, x2 in scenes:
            res = {}
            for be in ("bk", "scipy"):
                labelling.MOVE_BACKEND = be
                c = time.process_time()
                r = fhgraph.estimate(x1, x2, None)
                times[be] += time.process_time() - c
                res[be] = r
            same += bool(np.array_equal(res["bk"].labels, res["scipy"].labels)
                         and np.array_equal(res["bk"].F, res["scipy"].F))
    finally:
        labelling.MOVE_BACKEND = orig
    return {"identical_scenes": same, "scenes": len(scenes), "synthetic": seeds,
            "bk_ms_per_scene": 1e3 * times["bk"] / len(scenes), "scipy_ms_per_scene": 1e3 * times["scipy"] / len(scenes)}


_CHILD = """
import json, os, resource, sys, time
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import fhgraph
from fhgraph.metrics import epipolar_error
from fhgraph.simulate import simulate
m = int(sys.argv[1])
sc = simulate(3, points_per_plane=m, off_plane_points=m, rng=0)
w, c = time.perf_counter(), time.process_time()
r = fhgraph.estimate(sc.x1, sc.x2, None)
w, c = time.perf_counter() - w, time.process_time() - c
print(json.dumps({"n": len(sc.x1), "wall_s": w, "cpu_s": c, "planes": len(r.H),
                  "sizes": sorted((int((r.labels == k).sum()) for k in r.H), reverse=True),
                  "F_error_px": epipolar_error(r.F, sc.x1_true, sc.x2_true),
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def scale(ms):
    rows = []
    for m in ms:
        out = subprocess.run([sys.executable, "-c", _CHILD, str(m)], capture_output=True, text=True,
                             cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)}, timeout=1200)
        if out.returncode != 0:
            rows.append({"n": 4 * m, "returncode": out.returncode, "stderr": out.stderr[-500:]})
        else:
            rows.append({**json.loads(out.stdout.strip().splitlines()[-1]), "returncode": 0})
        print("scale", rows[-1], flush=True)
    return rows


def default_sigma(data):
    """Misclassification, the F's median Sampson distance on the hand-labelled inliers and CPU time per
    setting. A scene where an estimate reports no F (Status.HOMOGRAPHY_ONLY: one homography and no
    parallax, AdelaideRMF-H's single-plane scenes) is left out of every F mean, MAGSAC++'s included."""
    out, per = {}, {}
    for label, kw in (("sigma=1", {"sigma": 1.0}), ("sigma='estimate'", {"sigma": "estimate"}),
                      ("sigma='auto' (default)", {})):
        err, med, cpu = [], [], []
        for x1, x2, lab in data.values():
            c = time.process_time()
            r = fhgraph.estimate(x1, x2, None, rng=0, **kw)
            cpu.append(time.process_time() - c)
            err.append(ba.misclassification(r.labels, lab))
            med.append(None if r.F is None else float(np.median(np.sqrt(sampson_F(r.F, x1[lab > 0], x2[lab > 0])))))
        per[label] = med
        out[label] = {"misclassification_pct": 100 * float(np.mean(err)), "cpu_ms": 1e3 * float(np.mean(cpu))}
    med = []
    for x1, x2, lab in data.values():
        F, _ = cv2.findFundamentalMat(x1, x2, cv2.USAC_MAGSAC, 2.576, 0.999, 10000)
        med.append(float(np.median(np.sqrt(sampson_F(F, x1[lab > 0], x2[lab > 0])))))
    per["OpenCV MAGSAC++"] = med
    out["OpenCV MAGSAC++"] = {"misclassification_pct": None, "cpu_ms": None}
    common = [s for s in range(len(med)) if all(v[s] is not None for v in per.values())]
    for label, v in per.items():
        out[label]["F_median_sampson_px"] = float(np.mean([v[s] for s in common]))
        out[label]["scenes_without_F"] = int(sum(x is None for x in v))
    out["F_scenes"] = len(common)
    return out


def synthetic_F(seeds):
    out = {}
    for wrong in (0.3, 0.4, 0.5, 0.7):
        e = {"estimate(None)": [], "planes=False": [], "MAGSAC++": [], "true labels": []}
        for seed in range(seeds):
            sc, x1, x2 = contaminated(seed, wrong)
            e["estimate(None)"].append(epipolar_error(fhgraph.estimate(x1, x2, None).F, sc.x1_true, sc.x2_true))
            e["planes=False"].append(epipolar_error(fhgraph.estimate(x1, x2, None, planes=False).F,
                                                    sc.x1_true, sc.x2_true))
            F, _ = cv2.findFundamentalMat(x1, x2, cv2.USAC_MAGSAC, 2.576, 0.999, 10000)
            e["MAGSAC++"].append(epipolar_error(F, sc.x1_true, sc.x2_true) if F is not None and F.shape == (3, 3)
                                 else float("inf"))
            e["true labels"].append(epipolar_error(fhgraph.estimate(sc.x1, sc.x2, sc.labels).F, sc.x1_true, sc.x2_true))
        out[f"{int(100 * wrong)}%"] = {k: float(np.median(v)) for k, v in e.items()}
    return out


def markdown(res) -> str:
    m = res["meta"]
    L = [f"# Raw matches: speed per stage, scale, default sigma, F ({m['date']})", "",
         f"{m['machine']}; load average at start {m['load']}; OPENBLAS_NUM_THREADS={m['blas']}. Produced by "
         "`benchmarks/bench_raw.py` (its docstring defines every number). CPU time (process_time, one BLAS "
         "thread) is the budget measure: the machine is shared with other jobs, so wall time is inflated.", ""]
    s = res["stages"]
    L += [f"## 1. Time per stage, AdelaideRMF-H, default settings ({m['runs']} runs x 19 scenes)", "",
          f"**Mean per scene: {s['total_cpu_ms']:.1f} ms CPU** ({s['total_wall_ms']:.1f} ms wall). Target: 100 ms.", "",
          "| stage | CPU ms | wall ms |", "|:---|---:|---:|"]
    for k, v in sorted(s["stages"].items(), key=lambda kv: -kv[1]["cpu_ms"]):
        L.append(f"| {k} | {v['cpu_ms']:.1f} | {v['wall_ms']:.1f} |")
    L += ["", "Per scene (CPU ms): " + ", ".join(f"{k} {v:.0f}" for k, v in s["per_scene_cpu_ms"].items()), ""]
    f = res["five_hundred"]
    L += [f"## 2. {f['n']} matches (30% wrong), median of {f['seeds']} scenes", "",
          f"`estimate(None)`: **{f['auto_median_cpu_ms']:.1f} ms CPU** ({f['auto_median_wall_ms']:.1f} ms wall); "
          f"target 100 ms. Labelled path (`estimate` with the true labels, correct matches): "
          f"{f['labelled_median_cpu_ms']:.1f} ms CPU. F alone (`estimate(None, planes=False)`): "
          f"{f['planes_false_median_cpu_ms']:.1f} ms CPU; OpenCV's `findFundamentalMat(USAC_MAGSAC)` (1 px, 0.999, "
          f"10000) on the same matches: {f['magsac_median_cpu_ms']:.1f} ms CPU.", ""]
    if res.get("backends"):
        b = res["backends"]
        L += ["## 3. Max-flow backends of the alpha-expansion moves", "",
              f"Identical labels and F (bit for bit) on {b['identical_scenes']} of {b['scenes']} scenes (the 19 "
              f"AdelaideRMF-H scenes and {b['synthetic']} synthetic ones of section 2); "
              f"`estimate(None)` per scene: PyMaxflow (BK) {b['bk_ms_per_scene']:.1f} ms, scipy maximum_flow "
              f"{b['scipy_ms_per_scene']:.1f} ms CPU.", ""]
    L += ["## 4. Scale: `simulate(3, points_per_plane=m, off_plane_points=m, rng=0)`, N = 4 m", "",
          "| N | wall s | CPU s | CPU us / match | peak RSS MB | planes (true 3) | sizes | F error px | rc |",
          "|---:|---:|---:|---:|---:|---:|:---|---:|---:|"]
    for r in res["scale"]:
        if r["returncode"]:
            L.append(f"| {r['n']} | - | - | - | - | - | - | - | {r['returncode']} |")
            continue
        sizes = ", ".join(str(v) for v in r["sizes"][:8])
        L.append(f"| {r['n']} | {r['wall_s']:.2f} | {r['cpu_s']:.2f} | {1e6 * r['cpu_s'] / r['n']:.0f} | "
                 f"{r['peak_rss_mb']:.0f} | {r['planes']} | {sizes} | {r['F_error_px']:.3f} | 0 |")
    L += ["", "Rules at large N: OpenCV's robust F sees a stratified subsample of at most 5000 matches "
          "(`PlaneDetectionOptions.F_max_matches`; its F is then scored and refined on all), the plane search "
          "at most 2500 (`max_matches`; all matches are then assigned to the planes found, by the chi-square "
          "rule above 2500), the energy's cost per plane is multiplied by max(1, n / 1000) for n matches "
          "searched (`fhgraph.api.AUTO_COST_MATCHES`), and a plane needs max(8, N / 500) matches "
          "(`AUTO_SUPPORT_DIVISOR`). On AdelaideRMF-H (N <= 2084) the support rule never applies (8 for "
          "N <= 4000); the cost scaling applies to bonhall (1068) and unihouse (2084) only, and left the mean "
          "misclassification unchanged (5.48% with and without, 2 runs; 5.87% with n / 500).", ""]
    ds = res["default_sigma"]
    L += ["## 5. The default sigma on AdelaideRMF-H (1 run)", "",
          f"F means over the {ds['F_scenes']} scenes where every row reports an F (a scene where one homography "
          "holds the matches with no parallax off it gets Status.HOMOGRAPHY_ONLY and no F).", "",
          "| setting | misclassification % | F: median Sampson px of hand inliers (mean over scenes) | scenes without F "
          "| CPU ms |", "|:---|---:|---:|---:|---:|"]
    for k, v in ds.items():
        if k == "F_scenes":
            continue
        mis = "-" if v["misclassification_pct"] is None else f"{v['misclassification_pct']:.2f}"
        cpu = "-" if v["cpu_ms"] is None else f"{v['cpu_ms']:.0f}"
        L.append(f"| {k} | {mis} | {v['F_median_sampson_px']:.4f} | {v['scenes_without_F']} | {cpu} |")
    L += ["", "'auto': the noise sigma is measured (`robust_sigma`); planes and outliers are sought at "
          "max(sigma, 1 px) (`AUTO_PLANE_SIGMA`); after each refinement every plane k is re-assigned at "
          "its own tolerance sigma^2 + tau_k^2 (`fhgraph.detection.plane_tolerances`: the robust excess of "
          "its homography errors over sigma); the final F and H are refined at the measured sigma: on the "
          "matches within its epipolar bound under the robust F the noise was measured from, each plane by "
          "its flat core at sigma (`fhgraph.detection.plane_cores`), with a Cauchy loss at 2 sigma. The "
          "plane tolerances were chosen on these scenes (single runs of: planes at c sigma for "
          "c = 3, 4; floors 0.75, 1, 1.5; with and without per-plane tolerance), so optimistic; the last "
          "refinement was chosen on the Corridor's SIFT matches and the sequences' corner tracks "
          "(`benchmarks/results/images.md`), not on these. The tolerance adds tau_k^2 to both components of "
          "a plane's homography residual (15). Adding it "
          "along the epipolar direction only, as the relief model of the labelled path does (score a^2 / "
          "sigma^2 + b^2 / (sigma^2 + tau_k^2), a and b the components across and along, tau_k from the median "
          "b^2 of the plane's matches), was measured worse on 2026-12-20: 6.17% against 5.35% misclassified "
          "(`bench_adelaide.py --quick`, 2 runs; johnsona 3% -> 8%, library 4% -> 8%, unihouse 3% -> 5%): a "
          "tolerance tighter across the epipolar lines turns matches of the hand-labelled planes away.", ""]
    L += ["## 6. F on synthetic scenes: median epipolar error (18), px", "",
          "| wrong matches | estimate(None) | planes=False | OpenCV MAGSAC++ | true labels | estimate(None) / true |",
          "|---:|---:|---:|---:|---:|---:|"]
    for k, v in res["synthetic_F"].items():
        L.append(f"| {k} | {v['estimate(None)']:.3f} | {v['planes=False']:.3f} | {v['MAGSAC++']:.3f} | "
                 f"{v['true labels']:.3f} | {v['estimate(None)'] / v['true labels']:.2f} |")
    return "\n".join(L) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="1 run, N up to 2*10^4, 4 seeds, no backend comparison")
    ap.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results")
    args = ap.parse_args(argv)
    data = {s: ba.load_scene(s) for s in ba.scene_names()}
    x1, x2, _ = data["johnsona"]
    fhgraph.estimate(x1, x2, None)  # imports and first calls
    runs = 1 if args.quick else 3
    res = {"meta": {"date": time.strftime("%Y-%m-%d %H:%M:%S"), "machine": f"{platform.processor() or platform.machine()}, "
                    f"{os.cpu_count()} CPUs, Python {platform.python_version()}, numpy {np.__version__}, "
                    f"OpenCV {cv2.__version__}", "load": [round(v, 2) for v in os.getloadavg()],
                    "blas": os.environ.get("OPENBLAS_NUM_THREADS"), "runs": runs}}
    res["stages"] = stages(data, runs)
    print("stages", res["stages"]["total_cpu_ms"], flush=True)
    res["five_hundred"] = five_hundred(4 if args.quick else 8)
    print("500", res["five_hundred"], flush=True)
    res["backends"] = None if args.quick else backends(data)
    res["default_sigma"] = default_sigma(data)
    print("sigma", res["default_sigma"], flush=True)
    res["synthetic_F"] = synthetic_F(4 if args.quick else 30)
    print("F", res["synthetic_F"], flush=True)
    ms = [125, 250, 500, 1250, 2500, 5000] if args.quick else [125, 250, 500, 1250, 2500, 5000, 12500, 25000]
    res["scale"] = scale(ms)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "raw.json").write_text(json.dumps(res, indent=1))
    (args.out / "raw.md").write_text(markdown(res))
    print(markdown(res))
    return res


if __name__ == "__main__":
    main()
