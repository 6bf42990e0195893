"""The simulation of Chen & Suter (2009), Sec. III-A and Fig. 3: joint vs separate vs linear.

For every number of planes n in 1..4 and noise level sigma in {0.5, 1.0, 1.5, 2.0, 2.5} pixels,
``--trials`` synthetic scenes (:func:`fhgraph.simulate.simulate`: 20 points per plane, 20 points on
no plane, image points in [-256, 256]^2) are estimated by three methods:

* ``joint``    - the paper's SIMU: cost (16) over (e2, R, v_k), H_k compatible with F by construction;
* ``separate`` - the paper's LM: F by Sampson LM on all points, each H_k by Sampson LM on its plane;
* ``linear``   - the paper's NORM: normalized 8-point F (rank 2) and normalized DLT H_k.

Error indices, in pixels, measured on the noise-free points:

* H error: eq. (17), the RMS transfer distance d(x2_true, H_k x1_true) over the true points of plane
  k; one value per plane per trial, all planes of a setting pooled;
* F error: eq. (18), the RMS distance of the true points to the estimated epipolar lines in both
  images, over all true points of the scene; one value per trial.

Also recorded: the compatibility ||H^T F + F^T H|| / ||H^T F|| (0 = compatible, eq. 1), as the
maximum over the planes of one trial.

Outputs in ``--out``: ``simulation.png`` (laid out like Fig. 3: top row H error, bottom row F error,
one column per number of planes, medians per method), ``simulation.csv`` (one row per setting and
method: median and mean of both errors, compatibility; on the joint rows the 95% paired bootstrap
intervals of the joint/separate ratios of the medians and the number of trials where joint's F is
better) and ``simulation.md`` (the same as tables, plus the joint/separate ratios of the medians).
The Markdown is printed.

Every scene is drawn from its own seed ``(seed, n_planes, sigma index, trial, attempt)``, so a run
is reproducible and a setting does not depend on the number of trials of the others. A scene whose
plane is degenerate for an estimator (:class:`fhgraph.DegenerateError`) is redrawn; redraws are
counted in the outputs.

With ``--relief R`` every plane has relief R sigma (the RMS distance of its noise-free points to
its homography, :func:`fhgraph.simulate.simulate`) and a fourth method is estimated: ``relief``, the
joint model with each plane's relief estimated (``relief="estimate"``); the full relief study with
bootstrap intervals against these methods is ``benchmarks/bench_relief.py``.

Run::

    PYTHONPATH=. python3 examples/simulation.py --trials 100 --out out/simulation   # from the repo root
    PYTHONPATH=. python3 examples/simulation.py --trials 100 --relief 1 --out out/simulation_relief
"""

from __future__ import annotations

import argparse
import csv
import math
import time
from pathlib import Path

import numpy as np

import fhgraph
from fhgraph.metrics import compatibility, epipolar_error, transfer_error
from fhgraph.simulate import simulate

N_PLANES = (1, 2, 3, 4)
SIGMAS = (0.5, 1.0, 1.5, 2.0, 2.5)
METHODS = ("joint", "separate", "linear")
LABELS = {"joint": "joint (SIMU)", "separate": "separate (LM)", "linear": "linear (NORM)",
          "relief": "joint, relief estimated"}
MARKERS = {"joint": "o", "separate": "s", "linear": "^", "relief": "D"}
#: the estimate arguments of each method ("relief": the joint model with each plane's relief estimated)
KWARGS = {"joint": {"method": "joint"}, "separate": {"method": "separate"}, "linear": {"method": "linear"},
          "relief": {"method": "joint", "relief": "estimate"}}


def methods_for(relief: float) -> tuple:
    """The methods of a run: the paper's three, and "relief" when the scenes have relief."""
    return METHODS + (("relief",) if relief > 0 else ())
CSV_FIELDS = ("n_planes", "sigma", "method", "trials", "redraws", "H_median", "H_mean", "F_median", "F_mean",
              "compat_median", "not_converged", "H_ratio_lo", "H_ratio_hi", "F_ratio_lo", "F_ratio_hi",
              "F_joint_better")
#: bootstrap resamples of the trials for the intervals of the joint / separate ratios
BOOTSTRAP = 2000


def paired_ratio_interval(a: np.ndarray, b: np.ndarray, rng: np.random.Generator, level: float = 0.95,
                          resamples: int = BOOTSTRAP) -> tuple[float, float]:
    """Percentile bootstrap interval of median(a) / median(b), resampling trials in pairs.

    a, b: (trials, m) errors of two methods on the same trials (m values per trial, e.g. one per
    plane, pooled for the median). Each resample draws trials with replacement and takes both
    methods' values of the same trials, so the interval reflects how much the ratio of the medians
    depends on which scenes were drawn.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape or a.ndim != 2 or len(a) < 2:
        raise ValueError(f"a, b: expected two (trials >= 2, m) arrays of one shape, got {a.shape} and {b.shape}")
    idx = rng.integers(0, len(a), size=(resamples, len(a)))
    ratios = np.median(a[idx].reshape(resamples, -1), axis=1) / np.median(b[idx].reshape(resamples, -1), axis=1)
    q = (1.0 - level) / 2.0
    lo, hi = np.quantile(ratios, [q, 1.0 - q])
    return float(lo), float(hi)


def run_trial(n_planes: int, sigma: float, seed_key: tuple, relief: float = 0.0) -> tuple[dict, int]:
    """Estimate one scene by every method.

    Args:
        n_planes: number of planes of the scene.
        sigma: noise standard deviation, pixels.
        seed_key: tuple of non-negative ints seeding the scene; an attempt counter is appended.
        relief: each plane's relief in units of sigma (``simulate(relief=relief * sigma)``).

    Returns:
        ({method: {"H": list of eq. (17) errors (pixels, one per plane), "F": eq. (18) error
        (pixels), "compat": max over planes of the compatibility, "converged": bool}}, redraws).
    """
    for attempt in range(100):
        sc = simulate(n_planes, sigma=sigma, relief=relief * sigma, rng=np.random.default_rng([*seed_key, attempt]))
        out = {}
        try:
            for method in methods_for(relief):
                r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=sigma, **KWARGS[method])
                h_err = [transfer_error(r.H[k], sc.x1_true[sc.labels == k], sc.x2_true[sc.labels == k])
                         for k in sorted(r.H)]
                out[method] = {
                    "H": h_err,
                    "F": epipolar_error(r.F, sc.x1_true, sc.x2_true),
                    "compat": max(compatibility(H, r.F) for H in r.H.values()),
                    "converged": r.status != fhgraph.Status.MAX_ITERATIONS,
                }
        except fhgraph.DegenerateError:
            continue
        return out, attempt
    raise RuntimeError(f"run_trial: 100 degenerate scenes in a row for n_planes={n_planes}, sigma={sigma}")


def run(trials: int, seed: int, progress: bool = True, relief: float = 0.0) -> list[dict]:
    """All settings; one summary row per (n_planes, sigma, method), errors in pixels."""
    rows = []
    for n in N_PLANES:
        for si, sigma in enumerate(SIGMAS):
            acc = {m: {"H": [], "F": [], "compat": [], "nc": 0} for m in methods_for(relief)}
            redraws = 0
            for t in range(trials):
                res, extra = run_trial(n, sigma, (seed, n, si, t), relief)
                redraws += extra
                for m in methods_for(relief):
                    acc[m]["H"].extend(res[m]["H"])
                    acc[m]["F"].append(res[m]["F"])
                    acc[m]["compat"].append(res[m]["compat"])
                    acc[m]["nc"] += not res[m]["converged"]
            extra = {}
            if trials >= 2:
                rng = np.random.default_rng([seed, n, si, 1_000_000])
                Hj, Hs = (np.reshape(acc[m]["H"], (trials, n)) for m in ("joint", "separate"))
                Fj, Fs = (np.reshape(acc[m]["F"], (trials, 1)) for m in ("joint", "separate"))
                extra["H_ratio_lo"], extra["H_ratio_hi"] = paired_ratio_interval(Hj, Hs, rng)
                extra["F_ratio_lo"], extra["F_ratio_hi"] = paired_ratio_interval(Fj, Fs, rng)
                extra["F_joint_better"] = int(np.sum(Fj < Fs))
            for m in methods_for(relief):
                a = acc[m]
                rows.append({
                    "n_planes": n, "sigma": sigma, "method": m, "trials": trials, "redraws": redraws,
                    "H_median": float(np.median(a["H"])), "H_mean": float(np.mean(a["H"])),
                    "F_median": float(np.median(a["F"])), "F_mean": float(np.mean(a["F"])),
                    "compat_median": float(np.median(a["compat"])), "not_converged": a["nc"],
                    **(extra if m == "joint" else {}),
                })
            if progress:
                j, s = (next(r for r in rows[-len(acc):] if r["method"] == k) for k in ("joint", "separate"))
                print(f"n={n} sigma={sigma}: H joint/separate {j['H_median'] / s['H_median']:.3f}, "
                      f"F joint/separate {j['F_median'] / s['F_median']:.3f}", flush=True)
    return rows


def _row(rows, n, sigma, method):
    return next(r for r in rows if r["n_planes"] == n and r["sigma"] == sigma and r["method"] == method)


def markdown(rows: list[dict], trials: int, seed: int, seconds: float) -> str:
    """The results as Markdown tables (errors in pixels)."""
    methods = tuple(dict.fromkeys(r["method"] for r in rows))
    lines = [
        f"# Simulation of Chen & Suter (2009), Fig. 3 - {trials} trials per setting, seed {seed}",
        "",
        "Errors in pixels on the noise-free points: H = eq. (17) (one value per plane per trial, planes "
        "pooled), F = eq. (18) (one value per trial). 20 points per plane, 20 off-plane points. "
        f"Run time {seconds:.0f} s.",
        "",
        "## Ratios joint / separate of the medians, and compatibility",
        "",
        "compat = median over trials of max_k ||H_k^T F + F^T H_k|| / ||H_k^T F|| (0 = compatible). "
        f"[lo, hi]: 95% paired bootstrap interval of the ratio ({BOOTSTRAP} resamples of the trials; how "
        "much the ratio depends on which scenes were drawn). F better: trials where joint's F error is "
        "below separate's.",
        "",
        "| planes | sigma | H ratio | [lo, hi] | F ratio | [lo, hi] | F better | compat separate | compat joint "
        "| redraws | joint not conv. |",
        "|---:|---:|---:|:---:|---:|:---:|---:|---:|---:|---:|---:|",
    ]

    def interval(r, key):
        return f"[{r[key + '_lo']:.3f}, {r[key + '_hi']:.3f}]" if key + "_lo" in r else "-"

    for n in N_PLANES:
        for sigma in SIGMAS:
            j, s = _row(rows, n, sigma, "joint"), _row(rows, n, sigma, "separate")
            better = f"{j['F_joint_better']}/{trials}" if "F_joint_better" in j else "-"
            lines.append(f"| {n} | {sigma:.1f} | {j['H_median'] / s['H_median']:.3f} | {interval(j, 'H_ratio')} | "
                         f"{j['F_median'] / s['F_median']:.3f} | {interval(j, 'F_ratio')} | {better} | "
                         f"{s['compat_median']:.2e} | {j['compat_median']:.1e} | {j['redraws']} | "
                         f"{j['not_converged']} |")
    lines += ["", "## Median and mean errors (pixels)", "",
              "| planes | sigma | method | H median | H mean | F median | F mean |",
              "|---:|---:|:---|---:|---:|---:|---:|"]
    for n in N_PLANES:
        for sigma in SIGMAS:
            for m in methods:
                r = _row(rows, n, sigma, m)
                lines.append(f"| {n} | {sigma:.1f} | {m} | {r['H_median']:.4f} | {r['H_mean']:.4f} | "
                             f"{r['F_median']:.4f} | {r['F_mean']:.4f} |")
    return "\n".join(lines) + "\n"


def write_csv(rows: list[dict], path: Path) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_FIELDS)
        w.writeheader()
        for r in rows:  # the ratio columns are on the joint rows only
            w.writerow({k: (f"{v:.9g}" if isinstance(v, float) else v) for k in CSV_FIELDS for v in [r.get(k, "")]})


def plot(rows: list[dict], path: Path, trials: int) -> None:
    """Fig. 3 layout: H error (top) and F error (bottom) vs sigma, one column per number of planes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = tuple(dict.fromkeys(r["method"] for r in rows))
    fig, axes = plt.subplots(2, len(N_PLANES), figsize=(4 * len(N_PLANES), 7), sharex=True)
    for c, n in enumerate(N_PLANES):
        for r, (key, name) in enumerate((("H_median", "H error (17)"), ("F_median", "F error (18)"))):
            ax = axes[r, c]
            for m in methods:
                ax.plot(SIGMAS, [_row(rows, n, s, m)[key] for s in SIGMAS], marker=MARKERS[m], label=LABELS[m])
            ax.grid(alpha=0.3)
            if r == 0:
                ax.set_title(f"{n} plane{'s' if n > 1 else ''}")
            else:
                ax.set_xlabel("noise sigma [px]")
            if c == 0:
                ax.set_ylabel(f"median {name} [px]")
    axes[0, 0].legend()
    fig.suptitle(f"Chen & Suter (2009) Fig. 3 protocol, {trials} trials per setting")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> list[dict]:
    """Run the experiment, write PNG/CSV/MD to ``--out`` and print the Markdown; returns the rows."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=100, help="scenes per (planes, sigma) setting")
    ap.add_argument("--out", type=Path, default=Path("out/simulation"), help="output directory")
    ap.add_argument("--seed", type=int, default=0, help="base seed (non-negative)")
    ap.add_argument("--quiet", action="store_true", help="no per-setting progress lines")
    ap.add_argument("--relief", type=float, default=0.0,
                    help="each plane's relief in units of sigma (simulate(relief=)); > 0 adds the method 'relief' "
                         "(joint, relief='estimate')")
    args = ap.parse_args(argv)
    if args.trials < 1:
        ap.error(f"--trials: expected a positive integer, got {args.trials}")
    if args.seed < 0:
        ap.error(f"--seed: expected a non-negative integer, got {args.seed}")
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if not (math.isfinite(args.relief) and args.relief >= 0):
        ap.error(f"--relief: expected a finite number >= 0, got {args.relief}")
    rows = run(args.trials, args.seed, progress=not args.quiet, relief=args.relief)
    seconds = time.perf_counter() - t0
    bad = [r for r in rows if not all(math.isfinite(r[k]) for k in ("H_median", "F_median", "compat_median"))]
    if bad:
        raise RuntimeError(f"non-finite errors in {len(bad)} setting(s), first: {bad[0]}")
    write_csv(rows, args.out / "simulation.csv")
    md = markdown(rows, args.trials, args.seed, seconds)
    (args.out / "simulation.md").write_text(md)
    plot(rows, args.out / "simulation.png", args.trials)
    print(md)
    return rows


if __name__ == "__main__":
    main()
