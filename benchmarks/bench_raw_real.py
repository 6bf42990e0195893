"""F from raw matches of real scenes: ``fhgraph.estimate(x1, x2, None)`` against OpenCV MAGSAC++.

Two sets of real matches with the cameras' F as ground truth (``fundamental_from_cameras``), for
the settings below, side by side on the same matches:

* **photos**: SIFT matches of the bundled Corridor frames (``fhgraph.match``, its defaults), every
  pair (i, j) with j - i in (1, 2, 4, 6, 8): 34 pairs;
* **tracks**: the corner tracks of the three VGG sequences (Corridor 55 pairs, Wadham College 10,
  Merton College II 3; pairs with >= 30 shared tracks), each pair with 30% wrong matches added
  (uniform in the box of its corners, seeded by the pair): real corner noise (0.1-0.4 px) and real
  facades with relief;

and the synthetic scenes of ``bench_raw.py`` section 6 (30% and 50% wrong matches, sigma 1, 30
seeds; median epipolar error (18) against the noise-free points).

Settings: the default (``sigma="auto"``), ``planes=False`` (F alone) and ``sigma="estimate"`` (the
noise measured and used for everything). Per real pair: Zhang distance (``fhgraph.metrics.zhang_distance``,
20000 samples, image size, or the corners' box without images) of each F over MAGSAC++'s
(``cv2.USAC_MAGSAC``, 1 px, 0.999, 10000); reported: median and geometric mean of that ratio and
the number of pairs with ratio <= 1.2.

Run from the repository root: ``PYTHONPATH=. python benchmarks/bench_raw_real.py``; writes
``benchmarks/results/raw_real.md`` and ``raw_real.json`` (about 5 minutes).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

import fhgraph  # noqa: E402
from bench_raw import contaminated  # noqa: E402
from fhgraph.datasets import corridor, load_vgg  # noqa: E402
from fhgraph.errors import DegenerateError  # noqa: E402
from fhgraph.geometry import fundamental_from_cameras  # noqa: E402
from fhgraph.metrics import epipolar_error, zhang_distance  # noqa: E402

OUT = REPO / "benchmarks" / "results"
DATA = Path("/work/shared/data")
PHOTO_PAIRS = [(i, j) for i in range(11) for j in range(i + 1, 11) if j - i in (1, 2, 4, 6, 8)]
SETTINGS = {"default": {}, "planes=False": {"planes": False}, "sigma='estimate'": {"sigma": "estimate"}}


def run(x1, x2, kw):
    try:
        return fhgraph.estimate(x1, x2, None, **kw).F
    except DegenerateError:
        return None


def ratios(x1, x2, Fc, size):
    z = lambda F: np.inf if F is None else zhang_distance(F, Fc, size, samples=20000, rng=0)  # noqa: E731
    magsac, _ = cv2.findFundamentalMat(x1, x2, cv2.USAC_MAGSAC, 1.0, 0.999, 10000)
    zm = z(magsac)
    return {name: z(run(x1, x2, kw)) / zm for name, kw in SETTINGS.items()}


def photos():
    seq = corridor()
    out = []
    for i, j in PHOTO_PAIRS:
        m = fhgraph.match(seq.image_paths[i], seq.image_paths[j])
        out.append(ratios(m.x1, m.x2, fundamental_from_cameras(seq.P[i], seq.P[j]), seq.image_size))
    return out


def tracks():
    out = []
    for name in ("vgg_corridor", "vgg_wadham_college", "vgg_merton_college_2"):
        if name != "vgg_corridor" and not (DATA / name).exists():
            print(f"{DATA / name}: not found, left out", flush=True)
            continue
        s = corridor() if name == "vgg_corridor" else load_vgg(DATA / name)
        for i in range(len(s.view_names)):
            for j in range(i + 1, len(s.view_names)):
                both = (s.tracks[:, i] >= 0) & (s.tracks[:, j] >= 0)
                if both.sum() < 30:
                    continue
                x1, x2 = s.corners[i][s.tracks[both, i]], s.corners[j][s.tracks[both, j]]
                lo, hi = np.minimum(x1.min(0), x2.min(0)), np.maximum(x1.max(0), x2.max(0))
                size = s.image_size or tuple(int(v) for v in np.ceil(hi))
                g = np.random.default_rng(100 * i + j)
                n = int(round(0.3 / 0.7 * len(x1)))
                x1 = np.vstack([x1, g.uniform(lo, hi, (n, 2))])
                x2 = np.vstack([x2, g.uniform(lo, hi, (n, 2))])
                r = ratios(x1, x2, fundamental_from_cameras(s.P[i], s.P[j]), size)
                r["sequence"] = name
                out.append(r)
    return out


def synthetic():
    out = {}
    for wrong in (0.3, 0.5):
        e = {name: [] for name in SETTINGS} | {"MAGSAC++": []}
        for seed in range(30):
            sc, x1, x2 = contaminated(seed, wrong)
            for name, kw in SETTINGS.items():
                e[name].append(epipolar_error(run(x1, x2, kw), sc.x1_true, sc.x2_true))
            F, _ = cv2.findFundamentalMat(x1, x2, cv2.USAC_MAGSAC, 2.576, 0.999, 10000)
            e["MAGSAC++"].append(epipolar_error(F, sc.x1_true, sc.x2_true))
        out[f"{int(100 * wrong)}%"] = {k: float(np.median(v)) for k, v in e.items()}
    return out


def summary(rows):
    out = {}
    for name in SETTINGS:
        r = np.array([w[name] for w in rows])
        fin = np.isfinite(r)
        out[name] = {"median": float(np.median(r)), "gmean": float(np.exp(np.mean(np.log(r[fin])))),
                     "within_1.2": int(np.sum(r <= 1.2)), "pairs": len(r), "failed": int(np.sum(~fin))}
    return out


def markdown(res) -> str:
    L = ["# F from raw matches of real scenes against OpenCV MAGSAC++", "",
         "Written by `benchmarks/bench_raw_real.py` (its docstring defines every number). Ratio = Zhang distance "
         "to the cameras' F of ours over MAGSAC++'s on the same matches (< 1: ours closer).", ""]
    for key, title in (("photos", "SIFT matches of the Corridor frames"),
                       ("tracks", "the sequences' corner tracks + 30% wrong matches")):
        L += [f"## {title}", "", "| setting | median ratio | geometric mean | <= 1.2 | failed |", "|---|---|---|---|---|"]
        for name, v in res[key + "_summary"].items():
            L.append(f"| {name} | {v['median']:.3f} | {v['gmean']:.3f} | {v['within_1.2']} of {v['pairs']} "
                     f"| {v['failed']} |")
        L.append("")
    L += ["## Synthetic (bench_raw section 6): median epipolar error (18), px", "",
          "| wrong matches | " + " | ".join(list(SETTINGS) + ["MAGSAC++"]) + " |",
          "|---|" + "---|" * (len(SETTINGS) + 1)]
    for k, v in res["synthetic"].items():
        L.append(f"| {k} | " + " | ".join(f"{v[n]:.3f}" for n in list(SETTINGS) + ["MAGSAC++"]) + " |")
    return "\n".join(L) + "\n"


def main():
    res = {"photos": photos()}
    res["photos_summary"] = summary(res["photos"])
    print("photos", res["photos_summary"], flush=True)
    res["tracks"] = tracks()
    res["tracks_summary"] = summary(res["tracks"])
    print("tracks", res["tracks_summary"], flush=True)
    res["synthetic"] = synthetic()
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "raw_real.json").write_text(json.dumps(res, indent=1))
    (OUT / "raw_real.md").write_text(markdown(res))
    print(markdown(res))


if __name__ == "__main__":
    main()
