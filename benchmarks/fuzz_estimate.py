"""Hypothesis fuzzing of the estimate, its covariance queries and the CLI readers (issue 14, "done when").

Five targets (item 2 holds two), each run for its share of ``--seconds`` (default 150 s in all), with fresh random
examples on every pass (no example database; nothing written to the tree but the results file):

1. ``estimate(x1, x2, labels)``: random simulated scenes (0-3 planes, noise 0-5 px, general or
   sideways motion), optionally corrupted (points moved by up to 1e3 px, duplicated, labels shuffled),
   with random method, parameterization, sigma (a number or "estimate"), robust loss and solver options;
2. ``estimate(x1, x2, None)`` on small random scenes (labels detected), and on random scenes with up
   to 60 wrong matches, with and without the cameras' intrinsics, ``planes`` and ``relief`` at random;
   here only :class:`fhgraph.DegenerateError` is documented (the arguments are valid);
3. the covariance queries (``covariance_F``, ``covariance_H``, ``covariance_e2`` both forms,
   ``covariance_transfer`` at random points) of the results of 1;
4. ``fhgraph.cli.read_matches`` on random CSV text and random bytes (CSV and NPZ suffixes).

A failure is any exception other than the documented ones (ValueError, DegenerateError included,
and TypeError from ``estimate``; CLIError from the readers), a warning (a file the readers leave
open, ResourceWarning, included; but the documented GrossOutlierWarning of labelled matches far
beyond the chi-square bound, and the warning of labelled matches repeated exactly, whose result is
still checked), a result with non-finite
F, H or residuals, a status outside :class:`fhgraph.Status`, or a covariance that is not finite,
symmetric and positive semi-definite. The script writes ``benchmarks/results/fuzz.md``: what ran,
how many examples per target, and the failures with a reproducing example.

Run: ``PYTHONPATH=$PWD python benchmarks/fuzz_estimate.py [--seconds 150]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import traceback
import warnings
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import fhgraph
from fhgraph.cli import CLIError, read_matches
from fhgraph.api import GrossOutlierWarning
from fhgraph.simulate import simulate

OUT = Path(__file__).parent / "results" / "fuzz.md"
ALLOWED = (ValueError, TypeError)
SETTINGS = dict(deadline=None, database=None, max_examples=25, derandomize=False,
                suppress_health_check=list(HealthCheck))

counts: dict = {}
failures: dict = {}
outcomes: dict = {}


def _fail(target: str, what: str, example) -> None:
    failures.setdefault(target, [])
    if len(failures[target]) < 5:
        failures[target].append((what, repr(example)[:400]))


def _note(target: str, key: str) -> None:
    d = outcomes.setdefault(target, {})
    d[key] = d.get(key, 0) + 1


def _scene(seed, n_planes, sigma, motion, corrupt, n_bad):
    sc = simulate(n_planes, sigma=sigma, points_per_plane=12, off_plane_points=12 if n_planes < 2 else 4,
                  motion=motion, rng=seed)
    x1, x2, labels = sc.x1.copy(), sc.x2.copy(), sc.labels.copy()
    rng = np.random.default_rng(seed)
    idx = rng.choice(len(x1), min(n_bad, len(x1)), replace=False)
    if corrupt == "moved":
        x2[idx] += rng.uniform(-1e3, 1e3, (len(idx), 2))
    elif corrupt == "duplicated":
        x1[idx], x2[idx] = x1[0], x2[0]
    elif corrupt == "labels":
        labels[idx] = rng.permutation(labels[idx])
    return sc, x1, x2, labels


def _check_result(target, r, example):
    if not isinstance(r.status, fhgraph.Status):
        _fail(target, f"status {r.status!r} is not a Status", example)
    if r.F is None and r.status not in (fhgraph.Status.HOMOGRAPHY_ONLY, fhgraph.Status.ROTATION_ONLY):
        _fail(target, f"F is None with status {r.status}", example)
    arrays = [a for a in [r.F, r.residuals] + list(r.H.values()) if a is not None]  # F None: one homography
    if not all(np.all(np.isfinite(a)) for a in arrays):
        _fail(target, f"non-finite F, H or residuals (status {r.status})", example)
    _note(target, f"status {r.status}")


def _run(target, fn, example, allowed=ALLOWED):
    counts[target] = counts.get(target, 0) + 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # documented, and the result is still checked: labelled matches repeated exactly ("duplicated")
        warnings.filterwarnings("ignore", message=r"x1, x2: \d+ of \d+ matches repeat another exactly",
                                category=UserWarning)
        try:
            return fn()
        except allowed as exc:
            _note(target, f"{type(exc).__name__}: {str(exc)[:60]}")
        except GrossOutlierWarning:  # documented: labelled matches far beyond the chi-square bound
            _note(target, "GrossOutlierWarning")
        except Warning as w:
            _fail(target, f"warning {type(w).__name__}: {w}", example)
        except Exception as exc:  # noqa: BLE001 - any other exception is the finding
            _fail(target, f"{type(exc).__name__}: {exc} | {traceback.format_exc(limit=-2)[-300:]}", example)
    return None


scene_args = dict(seed=st.integers(0, 10_000), n_planes=st.integers(0, 3), sigma=st.sampled_from([0.0, 0.5, 1.0, 5.0]),
                  motion=st.sampled_from(["general", "sideways"]),
                  corrupt=st.sampled_from(["none", "moved", "duplicated", "labels"]), n_bad=st.integers(0, 30))
est_args = dict(method=st.sampled_from(["joint", "separate", "linear"]), par=st.sampled_from(["reduced", "full"]),
                sig=st.sampled_from([0.5, 1.0, 3.0, "estimate"]),
                robust=st.sampled_from([None, ("huber", 2.0), ("cauchy", 1.0), ("tukey", 4.0), ("tukey", 0.5)]),
                options=st.sampled_from([None, {"max_iterations": 1}, {"lambda_initial": 1e300},
                                         {"relative_tolerance": 1e-3}]))


def _estimate(seed, n_planes, sigma, motion, corrupt, n_bad, method, par, sig, robust, options):
    sc, x1, x2, labels = _scene(seed, n_planes, sigma, motion, corrupt, n_bad)
    kw = dict(method=method, sigma=sig, options=options)
    if method != "linear":
        kw.update(parameterization=par, robust=fhgraph.RobustLoss(*robust) if robust else None)
    return x1, x2, labels, kw


@settings(**SETTINGS)
@given(**scene_args, **est_args)
def fuzz_estimate(**a):
    x1, x2, labels, kw = _estimate(**a)
    r = _run("estimate", lambda: fhgraph.estimate(x1, x2, labels, **kw), a)
    if r is not None:
        _check_result("estimate", r, a)


@settings(**SETTINGS)
@given(**scene_args, **est_args, k=st.integers(0, 3), px=st.floats(-1e4, 1e4), py=st.floats(-1e4, 1e4))
def fuzz_covariance(k, px, py, **a):
    x1, x2, labels, kw = _estimate(**a)
    r = _run("covariance (estimate)", lambda: fhgraph.estimate(x1, x2, labels, **kw), a)
    if r is None:
        return
    ids = sorted(r.H)
    queries = [("covariance_F", r.covariance_F), ("covariance_e2", r.covariance_e2),
               ("covariance_e2(homogeneous)", lambda: r.covariance_e2(True))]
    if ids:
        q = ids[k % len(ids)]
        queries += [("covariance_H", lambda: r.covariance_H(q)),
                    ("covariance_transfer", lambda: r.covariance_transfer(q, np.array([[px, py]])))]
    for name, fn in queries:
        C = _run("covariance", fn, (name, a))
        if C is None:
            continue
        C = np.asarray(C)
        M = C.reshape(-1, C.shape[-1], C.shape[-1])
        ok = np.all(np.isfinite(M)) and np.allclose(M, np.swapaxes(M, 1, 2), rtol=1e-6, atol=1e-12 * np.abs(M).max())
        if ok:
            for m in M:
                w = np.linalg.eigvalsh(0.5 * (m + m.T))
                ok = ok and w.min() >= -1e-8 * max(w.max(), 1e-300)
        if not ok:
            _fail("covariance", f"{name}: not a finite symmetric PSD matrix (status {r.status})", a)
        _note("covariance", f"{name} returned")


@settings(**SETTINGS)
@given(seed=st.integers(0, 10_000), n_planes=st.integers(0, 2), sigma=st.sampled_from([0.0, 0.5, 1.0]),
       n=st.integers(0, 40), sig=st.sampled_from([0.5, 1.0, "estimate"]))
def fuzz_estimate_none(seed, n_planes, sigma, n, sig):
    # (simulate(0, off_plane_points=0) is a ValueError of simulate: a scene needs points; not fuzzed here)
    sc = simulate(n_planes, sigma=sigma, points_per_plane=20, off_plane_points=n + (8 if n_planes == 0 else 0), rng=seed)
    a = dict(seed=seed, n_planes=n_planes, sigma=sigma, off=n, sig=sig)
    r = _run("estimate(None)", lambda: fhgraph.estimate(sc.x1, sc.x2, None, sigma=sig), a,
             allowed=(fhgraph.DegenerateError,))  # valid arguments: any other ValueError is a finding
    if r is not None:
        _check_result("estimate(None)", r, a)


@settings(**SETTINGS)
@given(seed=st.integers(0, 10_000), n_planes=st.integers(0, 3), sigma=st.sampled_from([0.01, 0.5, 1.0, 2.0]),
       per=st.integers(4, 40), off=st.integers(0, 30), wrong=st.integers(0, 60),
       motion=st.sampled_from(["general", "sideways"]), planes=st.booleans(),
       relief=st.sampled_from([0.0, "estimate"]), calibrated=st.booleans())
def fuzz_estimate_none_wrong(seed, n_planes, sigma, per, off, wrong, motion, planes, relief, calibrated):
    # raw matches with wrong ones, with and without intrinsics (the cameras' own K)
    import cv2

    off = max(off, 8) if n_planes == 0 else off
    sc = simulate(n_planes, sigma=sigma, points_per_plane=per, off_plane_points=off, motion=motion, rng=seed)
    g = np.random.default_rng(seed)
    x1 = np.vstack([sc.x1, g.uniform(sc.x1.min(0), sc.x1.max(0), (wrong, 2))])
    x2 = np.vstack([sc.x2, g.uniform(sc.x2.min(0), sc.x2.max(0), (wrong, 2))])
    kw = dict(planes=planes, relief=relief)
    if calibrated:
        kw.update(K1=cv2.decomposeProjectionMatrix(sc.P1)[0], K2=cv2.decomposeProjectionMatrix(sc.P2)[0])
    a = dict(seed=seed, n_planes=n_planes, sigma=sigma, per=per, off=off, wrong=wrong, motion=motion, **kw)
    a.pop("K1", None), a.pop("K2", None)
    a["calibrated"] = calibrated
    r = _run("estimate(None), wrong matches", lambda: fhgraph.estimate(x1, x2, None, **kw), a,
             allowed=(fhgraph.DegenerateError,))
    if r is not None:
        _check_result("estimate(None), wrong matches", r, a)


csv_lines = st.lists(st.one_of(
    st.just("x1,y1,x2,y2"), st.just("x1,y1,x2,y2,label"), st.just("\ufeffx1,y1,x2,y2"),
    st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers().map(str),
                       st.text(max_size=4)), min_size=0, max_size=6).map(",".join)), max_size=12)


@settings(**SETTINGS)
@given(kind=st.sampled_from(["csv-text", "csv-bytes", "npz-bytes", "npz-valid"]), lines=csv_lines,
       blob=st.binary(max_size=300), n=st.integers(0, 12), label=st.sampled_from([None, "label"]))
def fuzz_readers(kind, lines, blob, n, label):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / ("m.npz" if kind.startswith("npz") else "m.csv")
        if kind == "csv-text":
            path.write_text("\n".join(lines), encoding="utf-8")
        elif kind == "npz-valid":
            rng = np.random.default_rng(n)
            arrays = {"x1": rng.normal(size=(n, 2)), "x2": rng.normal(size=(n, 2 if n % 3 else 3))}
            if label:
                arrays["label"] = rng.integers(-1, 3, n).astype(float if n % 2 else int)
            np.savez(path, **arrays)
        else:
            path.write_bytes(blob)
        counts["readers"] = counts.get("readers", 0) + 1
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("error")
            warnings.simplefilter("always", ResourceWarning)  # recorded, not raised: it comes when a file is freed
            try:
                x1, x2, labels = read_matches(path, label)
                _note("readers", "returned")
                if x1.shape != x2.shape or x1.ndim != 2 or x1.shape[1:] != (2,):
                    _fail("readers", f"returned shapes {x1.shape}, {x2.shape}", (kind, lines, blob))
            except CLIError as exc:
                _note("readers", f"CLIError: {str(exc).split(': ', 1)[-1][:50]}")
            except Warning as w:
                _fail("readers", f"warning {type(w).__name__}: {w}", (kind, lines, blob))
            except Exception as exc:  # noqa: BLE001
                _fail("readers", f"{type(exc).__name__}: {exc}", (kind, lines, blob))
            for w in seen:  # CPython frees an unclosed file when the exception is dropped, within this block
                if issubclass(w.category, ResourceWarning):
                    _fail("readers", f"warning ResourceWarning: {w.message}", (kind, lines, blob))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=150.0, help="total time budget (default 150 s)")
    args = ap.parse_args(argv)
    shares = [(fuzz_estimate, 0.3), (fuzz_covariance, 0.2), (fuzz_estimate_none, 0.1), (fuzz_estimate_none_wrong, 0.25),
              (fuzz_readers, 0.15)]
    spent = {}
    t_all = time.perf_counter()
    for fn, share in shares:
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < share * args.seconds:
            fn()  # 25 fresh examples per call
        spent[fn.__name__] = time.perf_counter() - t0
    total = time.perf_counter() - t_all
    lines = ["# Fuzzing: estimate, covariance queries, CLI readers (hypothesis)", "",
             f"`PYTHONPATH=$PWD python benchmarks/fuzz_estimate.py --seconds {args.seconds:g}`: {total:.0f} s in all, "
             f"hypothesis {__import__('hypothesis').__version__}, fresh random examples (no database). See the "
             "script's docstring for the strategies and what counts as a failure.", "",
             "| target | seconds | examples | failures |", "|:---|---:|---:|---:|"]
    names = {"fuzz_estimate": ["estimate"], "fuzz_covariance": ["covariance (estimate)", "covariance"],
             "fuzz_estimate_none": ["estimate(None)"], "fuzz_estimate_none_wrong": ["estimate(None), wrong matches"],
             "fuzz_readers": ["readers"]}
    for fn, _ in shares:
        for t in names[fn.__name__]:
            lines.append(f"| {t} | {spent[fn.__name__]:.0f} | {counts.get(t, 0)} | {len(failures.get(t, []))} |")
    lines += ["", "## Failures (up to 5 per target)", ""]
    if not failures:
        lines.append("None.")
    for t, fs in failures.items():
        for what, ex in fs:
            lines.append(f"- **{t}**: {what}\n  example: `{ex}`")
    lines += ["", "## Outcomes (most frequent per target)", ""]
    for t, d in outcomes.items():
        top = sorted(d.items(), key=lambda kv: -kv[1])[:8]
        lines.append(f"- {t}: " + "; ".join(f"{k} ({v})" for k, v in top))
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
