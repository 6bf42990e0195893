"""The planar test of ``estimate(x1, x2, None)``: pure rotations against translating scenes, by its NFA bound.

When one homography holds the matches, the matches off it are parallax or wrong matches; the test
(``fhgraph.api._no_parallax``, :mod:`fhgraph.detection.parallax`) calls parallax significant when the
best F = [e2]x H gathers more of them than chance at an NFA below ``PARALLAX_NFA_SHARE`` times the
detection's ``max_nfa`` (1). The two errors differ: a pure rotation or a planar scene called 3D gets an
F fitted to wrong matches with no sign of it; a 3D scene called planar comes back as the homography
alone (``Status.HOMOGRAPHY_ONLY``), which says so.

Two random sweeps, the same scenes at each share in ``SHARES`` (the default of the library and the
paper's a-contrario bound 1):

* **pure rotations**: ``tests/scenes.py``'s ``pure_rotation`` (0.05 rad about y, f = 500 px), 60-199
  matches, noise 0.2 / 0.5 / 1 px, 10-79 wrong matches uniform in the matches' bounding box; counted:
  the estimates that come back with an F (any status but HOMOGRAPHY_ONLY; a DegenerateError counts as
  no F);
* **translating scenes**: ``simulate(n_planes in 1..3, sigma in {0.2, 0.5, 1, 2}, 10-39 points per
  plane, 8-29 off them, general or sideways motion)`` plus 0-59 wrong matches; counted: HOMOGRAPHY_ONLY
  results, and among the scenes whose outcome differs between the shares, the error of the F that the
  larger share gives (``fhgraph.metrics.epipolar_error`` on the noise-free points, in units of sigma).

Writes ``benchmarks/results/planar_test.md``. Run from the repository root:
``PYTHONPATH=$PWD python benchmarks/bench_planar_test.py [--rotations 120] [--scenes 600]``.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

import fhgraph  # noqa: E402
import fhgraph.api  # noqa: E402
from fhgraph.metrics import epipolar_error  # noqa: E402
from fhgraph.simulate import simulate  # noqa: E402
from scenes import pure_rotation  # noqa: E402

SHARES = (1.0, 0.1)
OUT = REPO / "benchmarks" / "results" / "planar_test.md"


def _with_wrong(x1, x2, nw, rng):
    return (np.vstack([x1, rng.uniform(x1.min(0), x1.max(0), (nw, 2))]),
            np.vstack([x2, rng.uniform(x2.min(0), x2.max(0), (nw, 2))]))


def rotations(count: int) -> list:
    g = np.random.default_rng(11)
    out = []
    for _ in range(count):
        s, n, nw = float(g.choice([0.2, 0.5, 1.0])), int(g.integers(60, 200)), int(g.integers(10, 80))
        x1, x2, _, _ = pure_rotation(g, n, s)
        out.append(_with_wrong(x1, x2, nw, g))
    return out


def translating(count: int) -> list:
    g = np.random.default_rng(21)
    out = []
    for _ in range(count):
        sigma = float(g.choice([0.2, 0.5, 1.0, 2.0]))
        planes, per, off = int(g.integers(1, 4)), int(g.integers(10, 40)), int(g.integers(8, 30))
        motion, seed = str(g.choice(["general", "sideways"])), int(g.integers(1e6))
        sc = simulate(planes, sigma=sigma, points_per_plane=per, off_plane_points=off, motion=motion, rng=seed)
        x1, x2 = _with_wrong(sc.x1, sc.x2, int(g.integers(0, 60)), g)
        out.append((sc, x1, x2))
    return out


def _run(x1, x2):
    try:
        return fhgraph.estimate(x1, x2, None, rng=0)
    except fhgraph.DegenerateError:
        return None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rotations", type=int, default=120, help="pure rotations (default 120)")
    ap.add_argument("--scenes", type=int, default=600, help="translating scenes (default 600)")
    a = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    rot, tr = rotations(a.rotations), translating(a.scenes)
    default, res = fhgraph.api.PARALLAX_NFA_SHARE, {}
    for share in SHARES:
        fhgraph.api.PARALLAX_NFA_SHARE = share
        r_out = [_run(x1, x2) for x1, x2 in rot]
        t_out = [_run(x1, x2) for _, x1, x2 in tr]
        res[share] = (r_out, t_out)
        print(f"share {share}: done", flush=True)
    fhgraph.api.PARALLAX_NFA_SHARE = default
    hom = fhgraph.Status.HOMOGRAPHY_ONLY
    L = ["# The planar test: pure rotations against translating scenes, by its NFA bound", "",
         "Written by `benchmarks/bench_planar_test.py` (its docstring defines the sweeps). The library's default "
         f"share is {default}.", "",
         f"| share of max_nfa | pure rotations given an F (of {len(rot)}) | translating scenes returned as one "
         f"homography (of {len(tr)}) | DegenerateError (rotations, translating) |",
         "|---|---|---|---|"]
    for share, (r_out, t_out) in res.items():
        given = sum(r is not None and r.status != hom for r in r_out)
        homo = sum(r is not None and r.status == hom for r in t_out)
        L.append(f"| {share} | {given} | {homo} | {sum(r is None for r in r_out)}, {sum(r is None for r in t_out)} |")
    big, small = max(SHARES), min(SHARES)
    changed = [i for i, (p, q) in enumerate(zip(res[big][1], res[small][1]))
               if (p is not None and p.status != hom) and (q is not None and q.status == hom)]
    errs = sorted(epipolar_error(res[big][1][i].F, tr[i][0].x1_true, tr[i][0].x2_true) / tr[i][0].sigma
                  for i in changed)
    L += ["", f"Translating scenes with an F at share {big} and the homography alone at share {small}: {len(changed)}; "
          f"the error of their F at share {big} (epipolar error on the noise-free points / sigma): "
          + (", ".join(f"{e:.2f}" for e in errs) if errs else "none") + "."]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(L) + "\n")
    print("\n".join(L))


if __name__ == "__main__":
    main()
