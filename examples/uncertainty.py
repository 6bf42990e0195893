"""First-order uncertainty of the joint and the separate estimates: epipole ellipse, epipolar bands.

A synthetic scene (:func:`fhgraph.simulate.simulate`: 2 planes of 50 points, 50 points on no plane,
sigma = 1 px, image points in [-256, 256]^2) whose true epipole lies within 1000 px of the image
centre (seeds ``--seed``, ``--seed`` + 1, ... are tried until one does) is estimated jointly (the
paper's SIMU: H_k compatible with F) and separately (its LM: F from all points, each H_k from its own
plane). For each, :func:`fhgraph.plotting.plot_epipole_uncertainty` draws in view 2 the epipole with
its 95% confidence ellipse and 8 epipolar lines with their 95% bands; the two panels are written to
``--out``/uncertainty.png.

Printed: the seed used, the true and estimated epipoles, and the traces of the predicted covariances
(first order, :mod:`fhgraph.uncertainty`): trace Cov(vec F) (F of unit Frobenius norm), trace Cov(e2)
(pixels^2), trace Cov(vec H_k) (H_k of unit norm) and the mean over plane k's true points of
trace Cov(H_k x) (pixels^2), with the ratio joint / separate. The transfer covariance is the
geometric measure of a homography's accuracy; the trace of Cov(vec H_k) depends on how its entries
are scaled (those multiplying pixel coordinates dominate) and is printed for reference.

Run::

    PYTHONPATH=. python3 examples/uncertainty.py --out out/uncertainty   # from the repo root
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import fhgraph
from fhgraph.plotting import plot_epipole_uncertainty
from fhgraph.simulate import simulate

METHODS = ("joint", "separate")
MAX_EPIPOLE_DISTANCE = 1000.0  # pixels from the image centre
SIGMA = 1.0


def find_scene(seed: int, max_tries: int = 1000):
    """(seed, scene): the first seed from ``seed`` on whose true epipole lies within 1000 px of (0, 0)."""
    for s in range(seed, seed + max_tries):
        sc = simulate(2, sigma=SIGMA, points_per_plane=50, off_plane_points=50, rng=s)
        e = np.linalg.svd(sc.F)[0][:, 2]
        if abs(e[2]) > 1e-12 and np.linalg.norm(e[:2] / e[2]) < MAX_EPIPOLE_DISTANCE:
            return s, sc
    raise RuntimeError(f"find_scene: no seed in [{seed}, {seed + max_tries}) has an epipole within "
                       f"{MAX_EPIPOLE_DISTANCE:.0f} px")


def traces(result, scene) -> dict:
    """Traces of the predicted covariances of one estimate (see the module docstring)."""
    out = {"F": float(np.trace(result.covariance_F())), "e2": float(np.trace(result.covariance_e2()))}
    for k in sorted(result.H):
        out[f"H[{k}]"] = float(np.trace(result.covariance_H(k)))
        C = result.covariance_transfer(k, scene.x1_true[scene.labels == k])
        out[f"H[{k}] x"] = float(np.trace(C, axis1=1, axis2=2).mean())
    return out


def main(argv=None) -> dict:
    """Estimate, plot to ``--out``/uncertainty.png, print the traces; returns {method: traces}."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out/uncertainty"), help="output directory")
    ap.add_argument("--seed", type=int, default=0, help="first seed tried (non-negative)")
    args = ap.parse_args(argv)
    if args.seed < 0:
        ap.error(f"--seed: expected a non-negative integer, got {args.seed}")
    seed, sc = find_scene(args.seed)
    e = np.linalg.svd(sc.F)[0][:, 2]
    print(f"seed {seed}: true epipole ({e[0] / e[2]:.1f}, {e[1] / e[2]:.1f}) px, {len(sc.x1)} matches, "
          f"sigma {SIGMA} px")

    results = {m: fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=m, sigma=SIGMA) for m in METHODS}
    tr = {m: traces(r, sc) for m, r in results.items()}

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 5))
    half = np.array(sc.image_size, float) / 2
    for ax, m in zip(axes, METHODS):
        r = results[m]
        # the same seed for both panels: the same points get epipolar lines
        plot_epipole_uncertainty(r, sc.x1, sc.x2, ax=ax, level=0.95, n_lines=8, image_size=sc.image_size,
                                 image_origin=-half, rng=seed)
        pe = r.e2[:2] / r.e2[2]
        ax.set_title(f"{m}: e2 = ({pe[0]:.0f}, {pe[1]:.0f}) px, trace Cov(e2) = {tr[m]['e2']:.3g} px$^2$",
                     fontsize="medium")
    fig.suptitle(f"95% epipole ellipse and epipolar-line bands (first order), seed {seed}, sigma {SIGMA} px")
    fig.tight_layout()
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "uncertainty.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)

    for m, r in results.items():
        pe = r.e2[:2] / r.e2[2]
        print(f"{m:>8}: epipole ({pe[0]:.1f}, {pe[1]:.1f}) px, status {r.status}, final cost {r.final_cost:.2f} px^2")
    names = list(tr["joint"])
    print(f"\n{'trace of covariance':<28} {'joint':>11} {'separate':>11} {'joint/sep':>10}")
    units = {"F": "Cov(vec F)", "e2": "Cov(e2) [px^2]"}
    for n in names:
        label = units.get(n, f"Cov(vec {n})" if not n.endswith(" x") else f"mean Cov({n}) [px^2]")
        j, s = tr["joint"][n], tr["separate"][n]
        print(f"{label:<28} {j:>11.4g} {s:>11.4g} {j / s:>10.3f}")
    print(f"\nwrote {path}")
    return tr


if __name__ == "__main__":
    main()
