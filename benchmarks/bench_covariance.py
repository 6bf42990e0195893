"""Predicted covariances of the joint vs the separate estimates, and whether they hold in Monte Carlo.

Scenes: :func:`fhgraph.simulate.simulate` with 1-4 planes, 20 points per plane, 20 points on no plane,
sigma = 1 px, ``--scenes`` scenes per number of planes (scene t of n planes from the seed
``(seed, n, t, attempt)``; a scene degenerate for an estimator is redrawn). Each is estimated by
``fhgraph.estimate(method="joint")`` (the paper's SIMU) and ``method="separate"`` (its LM), sigma = 1.

1. **Predicted transfer covariance.** For each plane k: the mean over the plane's noise-free points
   x1_true of trace Cov(H_k x) (``result.covariance_transfer``, first order, px^2), for both methods;
   the ratio joint / separate per plane; the median over all (scene, plane) pairs of a plane count.
2. **Predicted epipole covariance.** trace ``result.covariance_e2()`` (px^2) joint / separate, over
   the scenes whose true epipole lies within 1000 px of the image centre; median and count.
3. **Monte Carlo.** For the first ``--mc-scenes`` scenes per plane count, ``--draws`` fresh noise
   draws (``Scene.with_noise``) are estimated by both methods. Per plane and method, over the
   plane's true points x1_true: the empirical mean squared transfer error E|H_k x1_true - x2_true|^2
   (around the truth, so bias counts; also the trace of the sample covariance of H_k x1_true around
   its mean), averaged over the points, divided by the predicted trace (mean over the draws of the
   mean over the points of trace Cov(H_k x)). A ratio of 1 means the estimator sits at its
   predicted (first-order, Cramer-Rao / KCR) covariance. The empirical joint / separate ratio is
   compared with the predicted one on the same planes. Medians over the planes of a plane count.

Results: ``benchmarks/results/covariance.md`` (and printed). Run from the repository root::

    PYTHONPATH=. python3 benchmarks/bench_covariance.py           # full run (a few minutes)
    PYTHONPATH=. python3 benchmarks/bench_covariance.py --quick --out /tmp/covariance.md   # smoke run
"""

from __future__ import annotations

import argparse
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
from fhgraph.simulate import simulate  # noqa: E402

N_PLANES = (1, 2, 3, 4)
METHODS = ("joint", "separate")
SIGMA = 1.0
POINTS_PER_PLANE = 20
OFF_PLANE_POINTS = 20
NEAR_EPIPOLE = 1000.0  # px from the image centre


def _scene(n: int, key: tuple):
    """A scene of n planes from the seed ``key`` and both estimates; redrawn when degenerate."""
    for attempt in range(100):
        sc = simulate(n, sigma=SIGMA, points_per_plane=POINTS_PER_PLANE, off_plane_points=OFF_PLANE_POINTS,
                      rng=np.random.default_rng([*key, attempt]))
        try:
            res = {m: fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=m, sigma=SIGMA) for m in METHODS}
        except fhgraph.DegenerateError:
            continue
        return sc, res, attempt
    raise RuntimeError(f"_scene: 100 degenerate scenes in a row for {n} planes")


def _true_epipole_distance(sc) -> float:
    e = np.linalg.svd(sc.F)[0][:, 2]
    return float(np.linalg.norm(e[:2] / e[2])) if abs(e[2]) > 1e-15 else float("inf")


def _mean_transfer_trace(r, k, x) -> float:
    return float(np.trace(r.covariance_transfer(k, x), axis1=1, axis2=2).mean())


def predicted(n: int, scenes: int, seed: int) -> dict:
    """Parts 1 and 2 for n planes: per-plane transfer traces and near-epipole traces, both methods."""
    tr = {m: [] for m in METHODS}
    ep = {m: [] for m in METHODS}
    redraws = not_converged = 0
    kept = []
    for t in range(scenes):
        sc, res, extra = _scene(n, (seed, n, t))
        redraws += extra
        not_converged += sum(r.status == fhgraph.Status.MAX_ITERATIONS for r in res.values())
        kept.append(sc)
        for k in range(n):
            x = sc.x1_true[sc.labels == k]
            for m in METHODS:
                tr[m].append(_mean_transfer_trace(res[m], k, x))
        if _true_epipole_distance(sc) < NEAR_EPIPOLE:
            try:
                vals = {m: float(np.trace(res[m].covariance_e2())) for m in METHODS}
            except ValueError:  # an estimated epipole beyond 1e6 px: no pixel covariance
                continue
            for m in METHODS:
                ep[m].append(vals[m])
    tj, ts = np.array(tr["joint"]), np.array(tr["separate"])
    ej, es = np.array(ep["joint"]), np.array(ep["separate"])
    return {
        "n_planes": n, "scenes": scenes, "redraws": redraws, "not_converged": not_converged,
        "transfer_ratio_median": float(np.median(tj / ts)),
        "transfer_ratio_q25": float(np.quantile(tj / ts, 0.25)),
        "transfer_ratio_q75": float(np.quantile(tj / ts, 0.75)),
        "transfer_joint_median": float(np.median(tj)), "transfer_separate_median": float(np.median(ts)),
        "near_epipoles": len(ej),
        "e2_ratio_median": float(np.median(ej / es)) if len(ej) else float("nan"),
        "e2_joint_median": float(np.median(ej)) if len(ej) else float("nan"),
        "e2_separate_median": float(np.median(es)) if len(es) else float("nan"),
        "scenes_kept": kept,
    }


def monte_carlo(n: int, sc, draws: int, key: tuple) -> list[dict]:
    """Part 3 for one scene: one row per plane, both methods (traces in px^2)."""
    rng = np.random.default_rng(key)
    masks = [sc.labels == k for k in range(n)]
    err = {m: [[] for _ in range(n)] for m in METHODS}  # per draw (M_k, 2) H x1_true - x2_true
    pred = {m: [[] for _ in range(n)] for m in METHODS}  # per draw mean trace Cov(H x1_true)
    failed = 0
    for _ in range(draws):
        s = sc.with_noise(SIGMA, rng)
        try:
            res = {m: fhgraph.estimate(s.x1, s.x2, s.labels, method=m, sigma=SIGMA) for m in METHODS}
        except fhgraph.DegenerateError:
            failed += 1
            continue
        for m, r in res.items():
            for k, msk in enumerate(masks):
                x, y = sc.x1_true[msk], sc.x2_true[msk]
                h = np.column_stack([x, np.ones(len(x))]) @ r.H[k].T
                err[m][k].append(h[:, :2] / h[:, 2:] - y)
                pred[m][k].append(_mean_transfer_trace(r, k, x))
    rows = []
    for k in range(n):
        row = {"plane": k, "draws": draws - failed}
        for m in METHODS:
            E = np.array(err[m][k])  # (draws, M_k, 2)
            mse = float((E ** 2).sum(axis=2).mean())  # mean over draws and points of |error|^2
            cov = float(np.mean([np.trace(np.cov(E[:, i].T)) for i in range(E.shape[1])]))
            p = float(np.mean(pred[m][k]))
            row[m] = {"mse": mse, "cov": cov, "pred": p}
        rows.append(row)
    return rows


def markdown(pred_rows: list[dict], mc: dict, args, seconds: float) -> str:
    L = [
        "# Predicted and Monte Carlo covariance: joint vs separate",
        "",
        f"`benchmarks/bench_covariance.py`: {args.scenes} scenes per plane count "
        f"(`simulate(n, sigma={SIGMA}, points_per_plane={POINTS_PER_PLANE}, off_plane_points={OFF_PLANE_POINTS})`), "
        f"seed {args.seed}; Monte Carlo on {args.mc_scenes} scenes per plane count with {args.draws} noise draws "
        f"each. Both methods estimated with sigma = {SIGMA} px. Run time {seconds:.0f} s.",
        "",
        "## Predicted covariance (first order), joint / separate",
        "",
        "transfer = mean over a plane's true points of trace Cov(H_k x) (px^2); ratio per plane, then median "
        "(and quartiles) over all (scene, plane) pairs. e2 = trace Cov(e2) (px^2) over the scenes whose true "
        f"epipole is within {NEAR_EPIPOLE:.0f} px of the image centre.",
        "",
        "| planes | scenes | transfer joint/sep median [q25, q75] | transfer joint | transfer sep | "
        "near epipoles | e2 joint/sep median | e2 joint | e2 sep | redraws | not conv. |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in pred_rows:
        L.append(f"| {r['n_planes']} | {r['scenes']} | {r['transfer_ratio_median']:.3f} "
                 f"[{r['transfer_ratio_q25']:.3f}, {r['transfer_ratio_q75']:.3f}] | "
                 f"{r['transfer_joint_median']:.4f} | {r['transfer_separate_median']:.4f} | {r['near_epipoles']} | "
                 f"{r['e2_ratio_median']:.3f} | {r['e2_joint_median']:.4g} | {r['e2_separate_median']:.4g} | "
                 f"{r['redraws']} | {r['not_converged']} |")
    L += [
        "",
        "## Monte Carlo: empirical vs predicted transfer covariance",
        "",
        "Per plane: emp = mean over the plane's true points of E|H_k x1_true - x2_true|^2 over the draws "
        "(MSE around the truth; cov = trace of the sample covariance around the mean), pred = mean over the "
        "draws of the mean over the points of trace Cov(H_k x) (px^2). Medians over the planes of the "
        f"{args.mc_scenes} scenes (n planes each).",
        "",
        "| planes | planes in MC | joint emp/pred (MSE) | joint emp/pred (cov) | sep emp/pred (MSE) | "
        "sep emp/pred (cov) | empirical joint/sep (MSE) | predicted joint/sep |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for n in N_PLANES:
        rows = mc[n]
        if not rows:
            continue

        def med(f):
            return float(np.median([f(r) for r in rows]))

        L.append(f"| {n} | {len(rows)} | {med(lambda r: r['joint']['mse'] / r['joint']['pred']):.3f} | "
                 f"{med(lambda r: r['joint']['cov'] / r['joint']['pred']):.3f} | "
                 f"{med(lambda r: r['separate']['mse'] / r['separate']['pred']):.3f} | "
                 f"{med(lambda r: r['separate']['cov'] / r['separate']['pred']):.3f} | "
                 f"{med(lambda r: r['joint']['mse'] / r['separate']['mse']):.3f} | "
                 f"{med(lambda r: r['joint']['pred'] / r['separate']['pred']):.3f} |")
    L += ["", "### Every Monte Carlo plane", "",
          "| planes | scene | plane | draws | joint emp MSE | joint pred | sep emp MSE | sep pred |",
          "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for n in N_PLANES:
        for r in mc[n]:
            L.append(f"| {n} | {r['scene']} | {r['plane']} | {r['draws']} | {r['joint']['mse']:.4f} | "
                     f"{r['joint']['pred']:.4f} | {r['separate']['mse']:.4f} | {r['separate']['pred']:.4f} |")
    return "\n".join(L) + "\n"


def main(argv=None) -> dict:
    """Run the benchmark, write the Markdown to ``--out`` and print it; returns the results."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", type=int, default=50, help="scenes per number of planes (predicted part)")
    ap.add_argument("--mc-scenes", type=int, default=2, help="Monte Carlo scenes per number of planes")
    ap.add_argument("--draws", type=int, default=200, help="noise draws per Monte Carlo scene")
    ap.add_argument("--seed", type=int, default=0, help="base seed (non-negative)")
    ap.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results" / "covariance.md",
                    help="Markdown file to write")
    ap.add_argument("--quick", action="store_true", help="smoke run: 4 scenes, 1 MC scene of 10 draws")
    args = ap.parse_args(argv)
    if args.quick:
        args.scenes, args.mc_scenes, args.draws = 4, 1, 10
    for name in ("scenes", "draws"):
        if getattr(args, name) < 1:
            ap.error(f"--{name}: expected a positive integer, got {getattr(args, name)}")
    if not 0 <= args.mc_scenes <= args.scenes:
        ap.error(f"--mc-scenes: expected an integer in [0, --scenes={args.scenes}], got {args.mc_scenes}")
    if args.seed < 0:
        ap.error(f"--seed: expected a non-negative integer, got {args.seed}")
    t0 = time.perf_counter()
    pred_rows, mc = [], {}
    for n in N_PLANES:
        r = predicted(n, args.scenes, args.seed)
        scenes = r.pop("scenes_kept")
        pred_rows.append(r)
        print(f"{n} plane(s): predicted transfer joint/sep {r['transfer_ratio_median']:.3f}, "
              f"e2 joint/sep {r['e2_ratio_median']:.3f} ({r['near_epipoles']} near)  "
              f"[{time.perf_counter() - t0:.0f} s]", flush=True)
        mc[n] = []
        for t in range(args.mc_scenes):
            for row in monte_carlo(n, scenes[t], args.draws, (args.seed, n, t, 1_000_003)):
                mc[n].append({"scene": t, **row})
        if mc[n]:
            print(f"{n} plane(s): Monte Carlo joint emp/pred "
                  f"{np.median([x['joint']['mse'] / x['joint']['pred'] for x in mc[n]]):.3f}, separate "
                  f"{np.median([x['separate']['mse'] / x['separate']['pred'] for x in mc[n]]):.3f}  "
                  f"[{time.perf_counter() - t0:.0f} s]", flush=True)
    seconds = time.perf_counter() - t0
    md = markdown(pred_rows, mc, args, seconds)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(md)
    print(md)
    return {"predicted": pred_rows, "monte_carlo": mc}


if __name__ == "__main__":
    main()
