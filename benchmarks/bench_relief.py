"""The relief of real planes (``fhgraph.estimate(..., relief="estimate")``): simulation, covariance, real sequences, speed.

1. **Simulation.** :func:`fhgraph.simulate.simulate` scenes (20 points per plane, 20 on no plane,
   sigma = 1 px) whose planes have relief tau in {0, 0.5, 1, 2} x sigma (``simulate(relief=)``: the
   RMS Sampson distance (15) of a plane's noise-free points to its homography), 1-4 planes,
   ``--scenes`` scenes per setting (scene t from the seed ``(seed, n, tau index, t, attempt)``; a
   scene degenerate for an estimator is redrawn). Each by SIMU (``method="joint"``, the paper's
   model), LM (``method="separate"``) and RELIEF (``method="joint", relief="estimate"``). Errors on
   the noise-free points: F by eq. (18) (one per scene), H by eq. (17) against the plane's own
   homography (one per plane: the distance of H x to H_true x over the plane's noise-free points x of
   view 1; their view-2 points carry the relief, which no estimate of H can remove). Medians, the
   ratios of the medians RELIEF / LM and RELIEF / SIMU with 95% paired bootstrap intervals (trials resampled), and the share of planes whose tau_k stayed 0
   (at tau = 0: the flat planes called flat).
2. **Covariance under relief.** For ``--mc-scenes`` scenes of 2 planes with relief tau = 0, sigma and 2 sigma,
   ``--draws`` draws of fresh relief and noise around one fixed geometry
   (:func:`fhgraph.simulate.displace_relief`, then noise), also with the true relief given instead of
   estimated (``relief=2.0``); RELIEF's predicted covariances against
   the empirical spread around the truth: for F (vec, on its 7-dim tangent), e2 (pixel position)
   and the transfers H_k x of the planes' noise-free points, the trace ratio (empirical mean
   squared error / mean predicted trace) and the NEES (mean of e^T C^+ e; its expectation is the
   dimension: 7, 2, 2).
3. **Real sequences.** The Corridor and the development sequences (``../shared/data/`` or
   ``--data``): the plane labels of ``fhgraph sequence`` (3D RANSAC, verified) for every pair; the
   mean Zhang distance of F to the cameras' F and the median eq. (17) of the H on the
   camera-consistent points, for SIMU, LM and RELIEF on the same labels in the same run; the ratios of
   the means with paired bootstrap intervals over the pairs; and the joint estimate given each plane's
   relief as measured on the sequence's 3D points (a diagnostic).
4. **Speed.** RELIEF against SIMU on 400 matches (3 planes), flat and with tau = sigma, interleaved.

Results: ``benchmarks/results/relief.md`` and ``relief.json``. Run from the repository root::

    PYTHONPATH=. python3 benchmarks/bench_relief.py               # full run (about 20 minutes)
    PYTHONPATH=. python3 benchmarks/bench_relief.py --quick --out /tmp/relief   # smoke run
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # steadier on a shared machine

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import fhgraph  # noqa: E402
from fhgraph.datasets import corridor, load_vgg  # noqa: E402
from fhgraph.evaluation import EvaluationOptions, evaluate_sequence  # noqa: E402
from fhgraph.geometry import fundamental_from_cameras, left_null_vector, project  # noqa: E402
from fhgraph.geometry.sampson import sampson_H  # noqa: E402
from fhgraph.metrics import epipolar_error, transfer_error, zhang_distance  # noqa: E402
from fhgraph.simulate import displace_relief, simulate  # noqa: E402

_spec = importlib.util.spec_from_file_location("fhgraph_example_simulation", REPO / "examples" / "simulation.py")
_sim = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_sim)
paired_ratio_interval = _sim.paired_ratio_interval  # the simulation example's bootstrap

SIGMA = 1.0
N_PLANES = (1, 2, 3, 4)
TAUS = (0.0, 0.5, 1.0, 2.0)  # x sigma
METHODS = {"SIMU": {"method": "joint"}, "LM": {"method": "separate"},
           "RELIEF": {"method": "joint", "relief": "estimate"}}
SEQUENCES = {"vgg_corridor": None, "vgg_wadham_college": (1024, 768), "vgg_merton_college_2": (1024, 768)}


def _transfer(H, x):
    y = np.column_stack([x, np.ones(len(x))]) @ np.asarray(H, dtype=float).T
    return y[:, :2] / y[:, 2:3]


def _trial(n, tau, key):
    for attempt in range(100):
        sc = simulate(n, sigma=SIGMA, relief=tau * SIGMA, rng=np.random.default_rng([*key, attempt]))
        try:
            rs = {m: fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=SIGMA, **kw) for m, kw in METHODS.items()}
        except fhgraph.DegenerateError:
            continue
        out = {}
        for m, r in rs.items():
            # H against the plane's true homography (the issue's eq. (17) target): its transfers of the
            # plane's noise-free points, not those points in view 2, which carry the relief itself
            out[m] = {"F": epipolar_error(r.F, sc.x1_true, sc.x2_true),
                      "H": [transfer_error(r.H[k], sc.x1_true[sc.labels == k],
                                           _transfer(sc.H[k], sc.x1_true[sc.labels == k])) for k in sorted(r.H)]}
        out["relief"] = [rs["RELIEF"].relief[k] for k in sorted(rs["RELIEF"].relief)]
        return out, attempt
    raise RuntimeError("100 degenerate scenes in a row")


def simulation(scenes: int, seed: int) -> list[dict]:
    rows, rng = [], np.random.default_rng(seed)
    for n in N_PLANES:
        for ti, tau in enumerate(TAUS):
            t0 = time.time()
            trials = [_trial(n, tau, (seed, n, ti, t))[0] for t in range(scenes)]
            F = {m: np.array([[t[m]["F"]] for t in trials]) for m in METHODS}
            H = {m: np.array([t[m]["H"] for t in trials]) for m in METHODS}
            row = {"n_planes": n, "tau": tau, "scenes": scenes,
                   "F_median": {m: float(np.median(F[m])) for m in METHODS},
                   "H_median": {m: float(np.median(H[m])) for m in METHODS},
                   "flat_kept": float(np.mean([v == 0 for t in trials for v in t["relief"]])),
                   "tau_median": float(np.median([v for t in trials for v in t["relief"]]))}
            for a, b in (("RELIEF", "LM"), ("RELIEF", "SIMU")):
                row[f"F_{a}/{b}"] = (float(np.median(F[a]) / np.median(F[b])), *paired_ratio_interval(F[a], F[b], rng))
                row[f"H_{a}/{b}"] = (float(np.median(H[a]) / np.median(H[b])), *paired_ratio_interval(H[a], H[b], rng))
            rows.append(row)
            print(f"  {n} planes, tau {tau}: F RELIEF/LM {row['F_RELIEF/LM'][0]:.3f} [{row['F_RELIEF/LM'][1]:.3f}, "
                  f"{row['F_RELIEF/LM'][2]:.3f}], H RELIEF/LM {row['H_RELIEF/LM'][0]:.3f} [{row['H_RELIEF/LM'][2]:.3f}], "
                  f"F RELIEF/SIMU {row['F_RELIEF/SIMU'][0]:.3f}, flat kept {row['flat_kept']:.3f} "
                  f"({time.time() - t0:.0f} s)", flush=True)
    return rows


def _epipole_px(F):
    e = left_null_vector(F)
    return e[:2] / e[2]


def covariance(mc_scenes: int, draws: int, seed: int, tau: float = 1.0, known: bool = False) -> dict:
    """Trace ratios and NEES of RELIEF's F, e2 and transfer covariances under fresh relief + noise."""
    acc = {"F": [], "e2": [], "transfer": []}
    nees = {"F": [], "e2": [], "transfer": []}
    used = 0
    for s in range(20 * mc_scenes):
        if used == mc_scenes:
            break
        base = simulate(2, sigma=0.0, rng=np.random.default_rng([seed, 99, s]))
        if np.linalg.norm(_epipole_px(base.F)) > 1000:  # a pixel covariance of e2 needs a finite epipole
            continue
        used += 1
        rng = np.random.default_rng([seed, 98, s])
        errs = {"F": [], "e2": [], "transfer": []}
        covs = {"F": [], "e2": [], "transfer": []}
        for _ in range(draws):
            X = displace_relief(base.X, base.labels, base.planes, base.P1, base.P2, base.H, tau * SIGMA, rng)
            x1 = project(base.P1, X) + SIGMA * rng.standard_normal((len(X), 2))
            x2 = project(base.P2, X) + SIGMA * rng.standard_normal((len(X), 2))
            r = fhgraph.estimate(x1, x2, base.labels, sigma=SIGMA, relief=tau * SIGMA if known else "estimate")
            Ft = base.F / np.linalg.norm(base.F)
            Ft = Ft if np.sum(Ft * r.F) > 0 else -Ft
            errs["F"].append((r.F - Ft).ravel())
            covs["F"].append(r.covariance_F())
            errs["e2"].append(_epipole_px(r.F) - _epipole_px(base.F))
            covs["e2"].append(r.covariance_e2())
            m = base.labels == 0
            y = np.column_stack([base.x1_true[m], np.ones(m.sum())]) @ r.H[0].T
            errs["transfer"].append((y[:, :2] / y[:, 2:3] - base.x2_true[m]))
            covs["transfer"].append(r.covariance_transfer(0, base.x1_true[m]))
        for q in ("F", "e2"):
            E, C = np.array(errs[q]), np.array(covs[q])
            acc[q].append(np.mean(np.sum(E * E, axis=1)) / np.mean(np.trace(C, axis1=1, axis2=2)))
            nees[q].append(np.mean([e @ np.linalg.pinv(c, rcond=1e-8, hermitian=True) @ e for e, c in zip(E, C)]))
        E, C = np.array(errs["transfer"]), np.array(covs["transfer"])  # (draws, M, 2), (draws, M, 2, 2)
        acc["transfer"].append(np.mean(np.sum(E * E, axis=2)) / np.mean(np.trace(C, axis1=2, axis2=3)))
        nees["transfer"].append(np.mean(np.einsum("dma,dmab,dmb->dm", E, np.linalg.inv(C), E)))
    return {q: {"trace_ratio": float(np.median(acc[q])), "nees": float(np.median(nees[q])),
                "dim": {"F": 7, "e2": 2, "transfer": 2}[q], "scenes": len(acc[q])} for q in acc}


BOOTSTRAP = 10000


def _oracle_relief(y1: np.ndarray, y2: np.ndarray, lab: np.ndarray) -> dict:
    """Each plane's relief from the sequence's 3D points: the RMS Sampson distance (15) of their
    projections to their own best homography (n / (n - 4) for its 8 parameters). A diagnostic, not an
    oracle of the truth: the 3D points are a reconstruction, so their scatter about a plane includes its
    triangulation noise (an upper bound of the physical relief)."""
    out = {}
    for k in sorted(set(lab[lab >= 0].tolist())):
        m = lab == k
        H = fhgraph.estimate_homography(y1[m], y2[m]).H
        out[k] = float(np.sqrt(np.sum(sampson_H(H, y1[m], y2[m])) / max(m.sum() - 4, 1)))
    return out


def real(data: Path, samples: int) -> dict:
    out = {}
    for name, size in SEQUENCES.items():
        seq = corridor() if name == "vgg_corridor" else load_vgg(data / name)
        doc = evaluate_sequence(seq, image_size=size, options=EvaluationOptions(samples=2000), progress=False)
        image_size = tuple(doc["image_size"])
        d = {m: [] for m in METHODS}
        h = {m: [] for m in METHODS}
        taus, oracle = [], []
        for rec in doc["pairs"]:
            i, j = rec["views"]
            x1, x2, rows = seq.pair(i, j)
            lab = np.asarray(rec["labels"])
            Fc = fundamental_from_cameras(seq.P[i], seq.P[j])
            X = seq.points3d[rows]
            y1, y2 = project(seq.P[i], X), project(seq.P[j], X)
            for m, kw in METHODS.items():
                r = fhgraph.estimate(x1, x2, lab, sigma=EvaluationOptions().sigma, **kw)
                d[m].append(zhang_distance(r.F, Fc, image_size, samples=samples, rng=0))
                h[m] += [transfer_error(H, y1[lab == k], y2[lab == k]) for k, H in r.H.items()]
                if m == "RELIEF":
                    taus += list(r.relief.values())
            r = fhgraph.estimate(x1, x2, lab, sigma=EvaluationOptions().sigma, relief=_oracle_relief(y1, y2, lab))
            oracle.append(zhang_distance(r.F, Fc, image_size, samples=samples, rng=0))
        boot = np.random.default_rng(0).integers(0, len(d["SIMU"]), size=(BOOTSTRAP, len(d["SIMU"])))
        D = {m: np.array(v) for m, v in d.items()}
        ratio = {f"RELIEF/{m}": [float(D["RELIEF"].mean() / D[m].mean()),
                                 *np.quantile(D["RELIEF"][boot].mean(1) / D[m][boot].mean(1), [0.025, 0.975]).tolist(),
                                 float(np.median(D["RELIEF"] / D[m]))] for m in ("SIMU", "LM")}
        out[name] = {"pairs": len(doc["pairs"]), "distance_mean": {m: float(np.mean(v)) for m, v in d.items()},
                     "distance": d, "ratio_of_means": ratio, "oracle_mean": float(np.mean(oracle)),
                     "h_median": {m: float(np.median(v)) for m, v in h.items()},
                     "planes": len(taus), "planes_with_relief": int(np.sum(np.array(taus) > 0)),
                     "relief_median_px": float(np.median([t for t in taus if t > 0])) if any(taus) else 0.0}
        print(f"  {name}: " + ", ".join(f"{m} {out[name]['distance_mean'][m]:.4f}" for m in METHODS), flush=True)
    return out


def speed(reps: int) -> dict:
    out = {}
    for tau in (0.0, 1.0):
        scs = [simulate(3, sigma=SIGMA, points_per_plane=100, off_plane_points=100, relief=tau, rng=s) for s in range(10)]
        T = {"SIMU": [], "RELIEF": []}
        for rep in range(reps):
            order = ("SIMU", "RELIEF") if rep % 2 else ("RELIEF", "SIMU")
            for sc in scs:
                for m in order:
                    t = time.perf_counter()
                    fhgraph.estimate(sc.x1, sc.x2, sc.labels, **METHODS[m])
                    T[m].append(time.perf_counter() - t)
        a, b = float(np.median(T["SIMU"])) * 1e3, float(np.median(T["RELIEF"])) * 1e3
        out[f"tau={tau}"] = {"SIMU_ms": a, "RELIEF_ms": b, "ratio": b / a}
        print(f"  speed, tau {tau}: SIMU {a:.2f} ms, RELIEF {b:.2f} ms, ratio {b / a:.2f}", flush=True)
    return out


def markdown(res: dict, args, seconds: float) -> str:
    L = ["# Relief of real planes: `relief=\"estimate\"` against the paper's joint model (SIMU) and separate LM", "",
         f"`benchmarks/bench_relief.py` (scenes {args.scenes}, Monte Carlo {args.mc_scenes} scenes x {args.draws} "
         f"draws, seed {args.seed}; {seconds:.0f} s). Errors in pixels; ratios of medians with 95% paired bootstrap "
         "intervals.", "", "## 1. Simulation (sigma = 1 px, 20 points per plane, 20 off-plane)", "",
         "| planes | tau/sigma | F: LM | SIMU | RELIEF | RELIEF/LM [95%] | RELIEF/SIMU [95%] | H: LM | RELIEF | "
         "H RELIEF/LM [95%] | planes at tau_k = 0 | median tau_k |",
         "|---:|---:|---:|---:|---:|---|---|---:|---:|---|---:|---:|"]
    for r in res["simulation"]:
        f, fs, hh = r["F_RELIEF/LM"], r["F_RELIEF/SIMU"], r["H_RELIEF/LM"]
        L.append(f"| {r['n_planes']} | {r['tau']:g} | {r['F_median']['LM']:.3f} | {r['F_median']['SIMU']:.3f} | "
                 f"{r['F_median']['RELIEF']:.3f} | {f[0]:.3f} [{f[1]:.3f}, {f[2]:.3f}] | {fs[0]:.3f} [{fs[1]:.3f}, "
                 f"{fs[2]:.3f}] | {r['H_median']['LM']:.3f} | {r['H_median']['RELIEF']:.3f} | {hh[0]:.3f} "
                 f"[{hh[1]:.3f}, {hh[2]:.3f}] | {r['flat_kept']:.3f} | {r['tau_median']:.3f} |")
    L += ["", "## 2. Covariance under relief (2 planes of 20 points; fresh relief and noise per draw; medians over "
          "the scenes)", "", "| relief | quantity | trace ratio (empirical / predicted) | NEES | dimension | scenes |",
          "|---|---|---:|---:|---:|---:|"]
    for t, c in res["covariance"].items():
        for q in ("F", "e2", "transfer"):
            L.append(f"| {t} | {q} | {c[q]['trace_ratio']:.3f} | {c[q]['nees']:.3f} | {c[q]['dim']} | "
                     f"{c[q]['scenes']} |")
    L += ["", "\"given\": the estimate with the true relief (``relief=2.0``) instead of ``\"estimate\"``: the model's "
          "covariance itself. With ``\"estimate\"``, a plane called flat adds its along variance beyond the noise to "
          "the covariance (the sandwich term of `fhgraph.uncertainty`): at tau = sigma most rough planes of 20 points "
          "are called flat, and the plain model's transfer NEES was 2.6."]
    L += ["", "## 3. Real sequences (labels of `fhgraph sequence`, sigma 0.5 px; mean Zhang distance to the cameras' "
          "F; median eq. (17) of H on the camera-consistent points)", "",
          "| sequence | pairs | F: SIMU | LM | RELIEF | H: SIMU | LM | RELIEF | planes with relief | median tau_k px |",
          "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name, r in res["real"].items():
        d, h = r["distance_mean"], r["h_median"]
        L.append(f"| {name} | {r['pairs']} | {d['SIMU']:.4f} | {d['LM']:.4f} | {d['RELIEF']:.4f} | {h['SIMU']:.4f} | "
                 f"{h['LM']:.4f} | {h['RELIEF']:.4f} | {r['planes_with_relief']} of {r['planes']} | "
                 f"{r['relief_median_px']:.3f} |")
    L += ["", "Per sequence, over its pairs: the ratio of the mean F distances with a 95% paired bootstrap interval "
          "(pairs resampled), the median of the per-pair ratios, and the joint estimate with each plane's relief "
          "measured on the sequence's 3D points (`_oracle_relief`: projections against their own best homography; "
          "the points are a reconstruction, so this includes triangulation noise).", "",
          "| sequence | RELIEF/SIMU [95%] | median per pair | RELIEF/LM [95%] | median per pair | F: 3D-point relief |",
          "|---|---|---:|---|---:|---:|"]
    for name, r in res["real"].items():
        a, b = r["ratio_of_means"]["RELIEF/SIMU"], r["ratio_of_means"]["RELIEF/LM"]
        L.append(f"| {name} | {a[0]:.3f} [{a[1]:.3f}, {a[2]:.3f}] | {a[3]:.3f} | {b[0]:.3f} [{b[1]:.3f}, {b[2]:.3f}] | "
                 f"{b[3]:.3f} | {r['oracle_mean']:.4f} |")
    L += ["", "## 4. Speed (400 matches, 3 planes; medians of interleaved runs)", "", "| scenes | SIMU ms | RELIEF ms | ratio |",
          "|---|---:|---:|---:|"]
    for k, v in res["speed"].items():
        L.append(f"| {k} | {v['SIMU_ms']:.2f} | {v['RELIEF_ms']:.2f} | {v['ratio']:.2f} |")
    return "\n".join(L) + "\n"


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", type=int, default=400, help="scenes per simulation setting (default 400)")
    ap.add_argument("--mc-scenes", type=int, default=8, help="Monte Carlo scenes (default 8)")
    ap.add_argument("--draws", type=int, default=200, help="Monte Carlo draws per scene (default 200)")
    ap.add_argument("--seed", type=int, default=0, help="seed of every scene (default 0)")
    ap.add_argument("--samples", type=int, default=20000, help="Zhang distance samples (default 20000)")
    ap.add_argument("--data", type=Path, default=REPO.parent / "shared" / "data",
                    help="folder of the development sequences (default ../shared/data)")
    ap.add_argument("--quick", action="store_true", help="a smoke run: 4 scenes, 2 x 10 draws, no real data")
    ap.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results", help="output folder")
    args = ap.parse_args(argv)
    if args.quick:
        args.scenes, args.mc_scenes, args.draws = 4, 2, 10
    t0 = time.time()
    res = {"simulation": simulation(args.scenes, args.seed)}
    print("covariance ...", flush=True)
    res["covariance"] = {f"tau={t:g} sigma": covariance(args.mc_scenes, args.draws, args.seed, t)
                         for t in (0.0, 1.0, 2.0)}
    res["covariance"]["tau=2 sigma, given"] = covariance(args.mc_scenes, args.draws, args.seed, 2.0, known=True)
    print(res["covariance"], flush=True)
    res["real"] = {} if args.quick else real(args.data, args.samples)
    res["speed"] = speed(3 if args.quick else 20)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "relief.json").write_text(json.dumps(res, indent=1))
    text = markdown(res, args, time.time() - t0)
    (args.out / "relief.md").write_text(text)
    print(text)
    return res


if __name__ == "__main__":
    main()
