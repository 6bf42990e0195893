"""Plane recovery of ``fhgraph.estimate(x1, x2, None)`` on simulated scenes, over many seeds.

The scale table of ``bench_raw.py`` shows one scene per size (rng 0); this one asks how often the
planes come out right. Scenes: ``simulate(3, points_per_plane=m, off_plane_points=m, rng=seed)``
(three planes and as many points off them, 1 px noise; the simulator's random cameras and planes,
from wide to narrow baselines), N = 4 m matches, seeds 0 .. SEEDS - 1, at the library's defaults
(``rng`` of the plane search 0); and the same scenes at N = 500 with 30% wrong matches added
(uniform in both images, as ``bench_raw.contaminated``).

Per setting:

* **3 planes**: scenes where exactly three planes are found; the mean number found;
* **recovered**: true planes g for which one found plane takes at least half of g's matches and
  draws at least half of its own matches from g (out of 3 per scene);
* **misclassification**: the AdelaideRMF protocol (``bench_adelaide.misclassification``: found
  planes matched one-to-one to the true ones by the Hungarian algorithm; on no plane and outlier are
  one class, as are off-plane points and wrong matches in the truth), mean over the scenes;
* **F**: median over the scenes of the epipolar error (18) on the noise-free points, and of its ratio
  to that of the estimate from the true labels (wrong matches labelled -2).

Writes ``benchmarks/results/planes.md`` and ``planes.json``. Run:
``PYTHONPATH=$PWD python benchmarks/bench_planes.py [--seeds 20]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_adelaide as ba  # noqa: E402

import fhgraph  # noqa: E402
from fhgraph.metrics import epipolar_error  # noqa: E402
from fhgraph.simulate import simulate  # noqa: E402

OUT = Path(__file__).resolve().parent / "results"
SIZES = (500, 2000, 10000)
WRONG = 0.3


def scene(m: int, seed: int, wrong: float = 0.0):
    """(simulated scene, x1, x2, true labels with wrong matches -2)."""
    sc = simulate(3, points_per_plane=m, off_plane_points=m, rng=seed)
    x1, x2, labels = sc.x1, sc.x2, sc.labels
    if wrong:
        gen = np.random.default_rng(1000 + seed)
        no = int(round(wrong / (1 - wrong) * len(x1)))
        lo, hi = np.minimum(x1.min(0), x2.min(0)), np.maximum(x1.max(0), x2.max(0))
        x1 = np.vstack([x1, gen.uniform(lo, hi, (no, 2))])
        x2 = np.vstack([x2, gen.uniform(lo, hi, (no, 2))])
        labels = np.concatenate([labels, np.full(no, -2)])
    return sc, x1, x2, labels


def recovered(found: np.ndarray, true: np.ndarray) -> int:
    """True planes (ids >= 0 in ``true``) that one found plane holds (see the docstring)."""
    n = 0
    for g in np.unique(true[true >= 0]):
        on_g = true == g
        for k in np.unique(found[on_g & (found >= 0)]):
            on_k = found == k
            both = np.sum(on_g & on_k)
            if both >= 0.5 * on_g.sum() and both >= 0.5 * on_k.sum():
                n += 1
                break
    return n


def run_setting(m: int, seeds: int, wrong: float) -> dict:
    rows = []
    for seed in range(seeds):
        sc, x1, x2, labels = scene(m, seed, wrong)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t = time.process_time()
            r = fhgraph.estimate(x1, x2, None)
            cpu = time.process_time() - t
            ref = fhgraph.estimate(x1, x2, labels)
        found = np.asarray(r.labels)
        truth = np.where(labels >= 0, labels + 1, 0)  # bench_adelaide's classes: 0 = no plane / outlier
        e = epipolar_error(r.F, sc.x1_true, sc.x2_true) if r.F is not None else float("nan")
        e_ref = epipolar_error(ref.F, sc.x1_true, sc.x2_true)
        rows.append({"seed": seed, "planes": len(r.H), "recovered": recovered(found, labels),
                     "misclassification": ba.misclassification(np.where(found >= 0, found, -1), truth),
                     "F_error": e, "F_error_true_labels": e_ref, "cpu_s": cpu,
                     "sizes": sorted((int(np.sum(found == k)) for k in r.H), reverse=True)})
    return {"m": m, "N": 4 * m + (int(round(wrong / (1 - wrong) * 4 * m)) if wrong else 0), "wrong": wrong,
            "rows": rows}


def markdown(res: dict) -> str:
    L = [f"# Plane recovery on simulated scenes ({res['date']})", "",
         f"`benchmarks/bench_planes.py` (its docstring defines every number); {res['seeds']} seeds per setting, "
         "three true planes each, library defaults.", "",
         "| N (wrong) | scenes with 3 planes | mean planes found | true planes recovered | misclassification % "
         "| F error (18) px, median | / true labels, median | CPU s per scene |",
         "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for s in res["settings"]:
        rows = s["rows"]
        n3 = sum(r["planes"] == 3 for r in rows)
        rec = sum(r["recovered"] for r in rows)
        ratio = [r["F_error"] / r["F_error_true_labels"] for r in rows if np.isfinite(r["F_error"])]
        label = f"{s['N']} ({100 * s['wrong']:.0f}%)" if s["wrong"] else f"{s['N']}"
        L.append(f"| {label} | {n3} of {len(rows)} | {np.mean([r['planes'] for r in rows]):.2f} | "
                 f"{rec} of {3 * len(rows)} | {100 * np.mean([r['misclassification'] for r in rows]):.2f} | "
                 f"{np.nanmedian([r['F_error'] for r in rows]):.3f} | {np.median(ratio):.2f} | "
                 f"{np.mean([r['cpu_s'] for r in rows]):.2f} |")
    L += ["", "Scenes not found with 3 planes (seed: planes found, their sizes):", ""]
    for s in res["settings"]:
        bad = [f"{r['seed']}: {r['planes']} ({', '.join(map(str, r['sizes']))})" for r in s["rows"] if r["planes"] != 3]
        label = f"N = {s['N']}" + (f", {100 * s['wrong']:.0f}% wrong" if s["wrong"] else "")
        L.append(f"- {label}: " + ("; ".join(bad) if bad else "none"))
    return "\n".join(L) + "\n"


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=20, help="scenes per setting (default 20)")
    ap.add_argument("--out", type=Path, default=OUT, help="results directory")
    args = ap.parse_args(argv)
    settings = [run_setting(n // 4, args.seeds, 0.0) for n in SIZES] + [run_setting(SIZES[0] // 4, args.seeds, WRONG)]
    res = {"date": time.strftime("%Y-%m-%d %H:%M"), "seeds": args.seeds, "settings": settings}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "planes.json").write_text(json.dumps(res, indent=1))
    (args.out / "planes.md").write_text(markdown(res))
    print(markdown(res))
    return res


if __name__ == "__main__":
    main()
