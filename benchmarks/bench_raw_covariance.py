"""Is the covariance of ``estimate(x1, x2, None)`` honest? Monte Carlo of the epipole's NEES.

One scene (``simulate(3, sigma=0, points_per_plane=60, off_plane_points=60, rng=5)``: 3 planes of
60 points, 60 points on no plane), redrawn ``--draws`` times with Gaussian noise sigma on every
coordinate and, in half of the settings, 50 wrong matches uniform in the image; each draw is
estimated from the raw matches at the defaults (labels detected, the noise measured; ``rng`` = the
draw). Per draw the NEES of the epipole, (e2 - e2_true)^T C^-1 (e2 - e2_true) with C =
``covariance_e2()``, which for an honest covariance follows chi-square with 2 degrees of freedom
(mean 2, median 1.39, 90th percentile 4.61). The estimate does not know the labels, so its
covariance leaves out the uncertainty of the labelling: the tail shows how much that matters.

Run from the repository root: ``PYTHONPATH=. python benchmarks/bench_raw_covariance.py [--draws 200]``;
writes ``benchmarks/results/raw_covariance.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import fhgraph
from fhgraph.geometry import left_null_vector
from fhgraph.simulate import simulate

OUT = Path(__file__).resolve().parent / "results" / "raw_covariance.md"


def nees(sigma: float, wrong: int, draws: int) -> np.ndarray:
    sc = simulate(3, sigma=0.0, points_per_plane=60, off_plane_points=60, rng=5)
    e = left_null_vector(sc.F)
    e_true = e[:2] / e[2]
    gen = np.random.default_rng(1)
    out = []
    for d in range(draws):
        x1 = np.vstack([sc.x1 + gen.normal(0, sigma, sc.x1.shape), gen.uniform(-256, 256, (wrong, 2))])
        x2 = np.vstack([sc.x2 + gen.normal(0, sigma, sc.x2.shape), gen.uniform(-256, 256, (wrong, 2))])
        r = fhgraph.estimate(x1, x2, None, rng=d)
        de = r.e2[:2] / r.e2[2] - e_true
        out.append(float(de @ np.linalg.solve(r.covariance_e2(), de)))
    return np.array(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--draws", type=int, default=200, help="draws per setting (default 200)")
    args = ap.parse_args(argv)
    L = ["# Covariance of estimate(x1, x2, None): Monte Carlo NEES of the epipole", "",
         f"Written by `benchmarks/bench_raw_covariance.py` (its docstring defines the protocol); {args.draws} draws per "
         "setting. An honest covariance gives chi-square with 2 degrees of freedom: mean 2, median 1.39, 90th "
         "percentile 4.61.", "",
         "| noise sigma px | wrong matches | NEES mean | median | 90th percentile | share above chi2_2 99% (9.21) |",
         "|---|---|---|---|---|---|"]
    for sigma in (0.3, 1.0):
        for wrong in (0, 50):
            v = nees(sigma, wrong, args.draws)
            L.append(f"| {sigma} | {wrong} | {v.mean():.2f} | {np.median(v):.2f} | {np.percentile(v, 90):.2f} "
                     f"| {np.mean(v > 9.21):.3f} |")
            print(L[-1], flush=True)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(L) + "\n")
    print("\n".join(L))


if __name__ == "__main__":
    main()
