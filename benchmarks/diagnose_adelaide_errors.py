"""Where the misclassification of ``fhgraph.estimate(x1, x2, None)`` on AdelaideRMF-H comes from (diagnosis; it
uses the hand labels, so nothing here is a result to tune on).

For each of the 19 H scenes and ``--runs`` seeds (rng = 0, 1, ...), the library defaults (sigma="auto"), the
protocol of ``bench_adelaide.misclassification`` (found planes matched one-to-one to the hand-labelled ones by the
Hungarian algorithm, "on no plane" and "outlier" both to the outlier class). Every misclassified point falls in
one of four kinds:

* **-1 vs plane**: hand-labelled on a plane, ours on no plane (-1: on F, off every homography found);
* **-2 vs plane**: hand-labelled on a plane, ours an outlier (-2: off F at the plane-search tolerance);
* **plane vs outlier**: a hand-labelled outlier that we put on a plane;
* **wrong plane**: on a plane in both, not the matched one (merges and splits).

For the two kinds that put a hand-labelled plane point off our planes, the table also gives how far such points
are, in pixels, from the hand-labelled plane itself: the Sampson distance (15) to the homography fitted (DLT) to
all of that plane's hand-labelled points, and the Sampson distance (14) to our F (median over those points).

Writes ``benchmarks/results/adelaide_errors.md``.
Run: ``PYTHONPATH=$PWD python benchmarks/diagnose_adelaide_errors.py [--runs 5]``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy.optimize import linear_sum_assignment  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_adelaide as ba  # noqa: E402

import fhgraph  # noqa: E402
from fhgraph.geometry import dlt_homography, sampson_F, sampson_H  # noqa: E402

KINDS = ("-1 vs plane", "-2 vs plane", "plane vs outlier", "wrong plane")
OUT = Path(__file__).resolve().parent / "results" / "adelaide_errors.md"


def kinds(labels: np.ndarray, true: np.ndarray) -> np.ndarray:
    """(N,) index into KINDS of each misclassified point, -1 where the point is right (the matching of
    ``bench_adelaide.misclassification``)."""
    f = np.where(labels < 0, 0, labels + 1)
    C = np.zeros((int(f.max()) + 1, int(true.max()) + 1), dtype=np.int64)
    np.add.at(C, (f, true), 1)
    to_true = {0: 0}
    if C.shape[0] > 1 and C.shape[1] > 1:
        r, c = linear_sum_assignment(-C[1:, 1:])
        to_true.update({int(a) + 1: int(b) + 1 for a, b in zip(r, c)})
    pred = np.array([to_true.get(int(v), -1) for v in f])
    out = np.full(len(true), -1)
    wrong = pred != true
    out[wrong & (true > 0) & (labels == -1)] = 0
    out[wrong & (true > 0) & (labels == -2)] = 1
    out[wrong & (true == 0)] = 2
    out[wrong & (true > 0) & (labels >= 0)] = 3
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args(argv)
    rows, total = [], np.zeros(len(KINDS))
    for name in ba.scene_names():
        x1, x2, t = ba.load_scene(name)
        H_true = {k: dlt_homography(x1[t == k], x2[t == k]) for k in range(1, t.max() + 1)}
        share, err, dist = np.zeros(len(KINDS)), [], {0: [], 1: []}
        for run in range(a.runs):
            r = fhgraph.estimate(x1, x2, None, rng=run)
            kd = kinds(r.labels, t)
            err.append(float(np.mean(kd >= 0)))
            share += np.bincount(kd[kd >= 0], minlength=len(KINDS)) / len(t) / a.runs
            for q in (0, 1):
                for i in np.flatnonzero(kd == q):
                    dH = float(np.sqrt(sampson_H(H_true[t[i]], x1[i:i + 1], x2[i:i + 1])[0]))
                    dF = float(np.sqrt(sampson_F(r.F, x1[i:i + 1], x2[i:i + 1])[0])) if r.F is not None else np.nan
                    dist[q].append((dH, dF))
        rows.append((name, len(t), 100 * float(np.mean(err)), 100 * share, dist))
        total += 100 * share / 19
        print(name, f"{rows[-1][2]:.2f}", np.round(100 * share, 2), flush=True)
    L = ["# AdelaideRMF-H: the kinds of misclassified points (diagnosis)", "",
         "Written by `benchmarks/diagnose_adelaide_errors.py` (its docstring defines the kinds); "
         f"`fhgraph.estimate(x1, x2, None)` at the defaults, {a.runs} runs (rng 0..{a.runs - 1}); shares in % of "
         "each scene's points, mean over runs. Distances: median over the points of that kind, pixels, to the "
         "hand-labelled plane's own DLT homography (Sampson (15)) and to our F (Sampson (14)).", "",
         "| scene | N | error % | " + " | ".join(f"{k} %" for k in KINDS) + " | -1 vs plane: to its H, to F px "
         "| -2 vs plane: to its H, to F px |", "|---|---:|---:|" + "---:|" * len(KINDS) + "---|---|"]

    def med(d):  # the distance to F is nan where the result has no F (one homography holds the matches)
        if not d:
            return "-"
        dF = [p[1] for p in d if np.isfinite(p[1])]
        return f"{np.median([p[0] for p in d]):.2f}, " + (f"{np.median(dF):.2f}" if dF else "no F")

    for name, n, e, s, d in rows:
        L.append(f"| {name} | {n} | {e:.2f} | " + " | ".join(f"{v:.2f}" for v in s) + f" | {med(d[0])} | {med(d[1])} |")
    L.append(f"| **mean** | | **{np.mean([r[2] for r in rows]):.2f}** | " + " | ".join(f"**{v:.2f}**" for v in total)
             + " | | |")
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text("\n".join(L) + "\n")
    print("\n".join(L))


if __name__ == "__main__":
    main()
