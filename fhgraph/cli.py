"""The ``fhgraph`` command line."""

from __future__ import annotations

import argparse
import sys

import numpy as np

__all__ = ["main"]


def _demo(args) -> int:
    from . import estimate
    from .metrics import compatibility, epipolar_error, transfer_error
    from .simulate import simulate

    sc = simulate(args.planes, sigma=args.sigma, rng=args.seed)
    print(f"synthetic scene: {args.planes} plane(s) of 20 points, 20 points on no plane, sigma {args.sigma} px")
    print(f"{'method':10s} {'F err (18) px':>14s} {'H err (17) px':>14s} {'compatibility':>14s}")
    for method in ("joint", "separate", "linear"):
        r = estimate(sc.x1, sc.x2, sc.labels, method=method, sigma=args.sigma)
        he = np.mean([transfer_error(r.H[k], sc.x1_true[sc.labels == k], sc.x2_true[sc.labels == k]) for k in r.H])
        comp = max(compatibility(H, r.F) for H in r.H.values())
        print(f"{method:10s} {epipolar_error(r.F, sc.x1_true, sc.x2_true):14.4f} {he:14.4f} {comp:14.2e}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fhgraph", description="Joint estimation of F and plane homographies.")
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="joint vs separate vs linear on a synthetic scene")
    d.add_argument("--planes", type=int, default=3)
    d.add_argument("--sigma", type=float, default=1.0)
    d.add_argument("--seed", type=int, default=0)
    d.set_defaults(func=_demo)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
