"""Large photos: ``fhgraph.match(..., max_size=)`` against full resolution, time, memory and accuracy.

The rendered rooms of ``bench_rendered.py`` (two textured walls and the floor, exact F and plane of
each pixel) at ``--size`` x ``--size`` pixels (default 3000, a 9-megapixel photo; the focal length
scales with the size, and the texture keeps its detail per pixel, as a sharper photo would). Per
scene and per ``max_size`` (None = full resolution), in a fresh process each (peak memory is the
process's): wall-clock time of ``fhgraph.match`` (default 8000 features) and of
``fhgraph.estimate(x1, x2, None)`` at its defaults, the process's peak resident memory, the number
of matches, their median distance to the true homography of the plane they lie on (full-resolution
pixels), the Zhang distance of the estimated F to the cameras' F (full-resolution pixels) and the
rendered planes with >= 20 matches found (the rule of ``bench_images.py``).

Run from the repository root: ``PYTHONPATH=. python benchmarks/bench_match_size.py [--scenes 4]``;
writes ``benchmarks/results/match_size.md`` and ``match_size.json``.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
OUT = HERE / "results"
SIZES = (None, 3200, 2000, 1600, 1024)


def one(seed: int, size: int, max_size) -> dict:
    sys.path.insert(0, str(REPO / "tests"))
    sys.path.insert(0, str(HERE))
    import fhgraph
    from bench_images import found_planes
    from bench_rendered import room
    from fhgraph.metrics import zhang_distance

    sc = room(np.random.default_rng(seed), size)
    t = time.perf_counter()
    m = fhgraph.match(*sc.images, max_size=max_size)
    t_match = time.perf_counter() - t
    t = time.perf_counter()
    r = fhgraph.estimate(m.x1, m.x2, None)
    t_est = time.perf_counter() - t
    px = np.clip(np.rint(m.x1).astype(int), 0, size - 1)
    gt = sc.plane_map[px[:, 1], px[:, 0]]
    err = np.full(len(m.x1), np.inf)
    for k, H in enumerate(sc.H):
        on = gt == k
        y = np.c_[m.x1[on], np.ones(on.sum())] @ H.T
        err[on] = np.linalg.norm(y[:, :2] / y[:, 2:] - m.x2[on], axis=1)
    big, hit = found_planes(gt, r.labels, list(r.H))
    return {"seed": seed, "size": size, "max_size": max_size, "matches": int(len(m.x1)),
            "t_match": t_match, "t_estimate": t_est,
            "peak_MiB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            "median_H_err": float(np.median(err[np.isfinite(err)])),
            "zhang": float(zhang_distance(r.F, sc.F, (size, size), samples=20000, rng=0)) if r.F is not None else None,
            "planes_big": len(big), "planes_found": len(hit)}


def markdown(rows, size: int) -> str:
    L = ["# Large photos: `fhgraph.match(..., max_size=)` (rendered rooms)", "",
         f"Written by `benchmarks/bench_match_size.py` (its docstring says what is measured); {size} x {size} px "
         f"images, {len({w['seed'] for w in rows})} scenes, {platform.processor() or platform.machine()}, "
         "one process per run. Medians over scenes; F error: Zhang distance to the cameras' F, full-resolution "
         "pixels; match error: median distance of the matches to their plane's true homography.", "",
         "| max_size | matches | match s | estimate s | peak memory MiB | match error px | F error px | "
         "planes >= 20 found |", "|---|---|---|---|---|---|---|---|"]
    for ms in SIZES:
        w = [x for x in rows if x["max_size"] == ms]
        if not w:
            continue
        med = lambda k: float(np.median([x[k] for x in w]))  # noqa: E731
        zs = [x["zhang"] for x in w if x["zhang"] is not None]
        L.append(f"| {'full' if ms is None else ms} | {med('matches'):.0f} | {med('t_match'):.2f} | "
                 f"{med('t_estimate'):.2f} | {med('peak_MiB'):.0f} | {med('median_H_err'):.3f} | "
                 f"{np.median(zs) if zs else float('nan'):.3f} | {sum(x['planes_found'] for x in w)} of "
                 f"{sum(x['planes_big'] for x in w)} |")
    return "\n".join(L) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", type=int, default=4, help="number of random scenes (default 4)")
    ap.add_argument("--size", type=int, default=3000, help="image side, px (default 3000)")
    ap.add_argument("--one", nargs=3, metavar=("SEED", "SIZE", "MAX_SIZE"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        seed, size, ms = int(args.one[0]), int(args.one[1]), None if args.one[2] == "None" else int(args.one[2])
        print(json.dumps(one(seed, size, ms)))
        return
    rows = []
    for seed in range(args.scenes):
        for ms in SIZES:  # interleaved: each setting sees the same machine load on average
            out = subprocess.run([sys.executable, __file__, "--one", str(seed), str(args.size), str(ms)],
                                 capture_output=True, text=True, check=True)
            rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
            print(rows[-1], flush=True)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "match_size.json").write_text(json.dumps(rows, indent=1))
    (OUT / "match_size.md").write_text(markdown(rows, args.size))
    print(markdown(rows, args.size))


if __name__ == "__main__":
    main()
