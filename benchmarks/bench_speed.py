"""Speed of ``fhgraph.estimate(method="joint")``: against PoseLib, reduced vs full (Table I), scaling.

Three measurements, all times wall clock (``time.perf_counter``) in milliseconds, memory in MiB:

1. **PoseLib.** 400 matches (``simulate(3, points_per_plane=100, off_plane_points=100, sigma=1.0)``).
   fhgraph: the whole ``fhgraph.estimate(x1, x2, labels, method="joint")`` (checks, linear estimates,
   Algorithm 1, graph building, LM, conversion back to pixels). PoseLib (C++): the same linear
   estimates (``eight_point`` on all points, ``dlt_homography`` per plane, pure numpy) followed by
   ``poselib.refine_fundamental`` on all points and one ``poselib.refine_homography`` per plane with
   ``{"loss_type": "TRIVIAL", "max_iterations": 100}``; reported with and without the linear part.
   ``fhgraph.estimate(method="separate")`` (the same separate problem as PoseLib's, in GTSAM) is timed
   too. The methods run interleaved, in an order that rotates every repetition.
2. **Table I of the paper.** Time of the joint estimate with ``parameterization="reduced"`` (eqs. 7, 9)
   over ``"full"`` (eqs. 3, 4), 1-4 planes of 20 points plus 20 points on no plane, sigma = 1 px;
   per scene both are timed interleaved (order alternating, best of a few runs each), the median of
   the per-scene ratios over many scenes is reported.
3. **Scaling.** Joint estimate time and peak memory for N matches (3 planes of N/4 points and N/4 on
   no plane), each size in a fresh subprocess: peak RSS of the estimate = VmHWM after the estimate
   (reset through /proc/self/clear_refs just before it) minus VmRSS before it; also the
   ``resource.getrusage`` maxrss increase and the ``tracemalloc`` peak of Python/numpy allocations
   (in a separate, untimed call). The slope of log(time) vs log(N) is fitted. Two modes: the
   default call, and the call with ``initial={"F": eight_point(x1, x2)}`` (8-point timed too), which
   skips the default initialization's plane-plus-parallax F candidates and so shows their cost
   (an earlier ``plane_parallax_F`` took a full SVD of an (N - n_k) x 3 matrix, quadratic in N in time
   and memory). A size whose peak memory, extrapolated from the smaller ones, would exceed a quarter
   of the available memory is not run; it is listed with its extrapolated time.

If the joint estimate takes more than twice PoseLib's time, it is profiled with cProfile and the
profile is summarized in the results.

Results: ``benchmarks/results/speed.md``, ``speed.json`` and ``speed_scaling.png``. Run from the
repository root::

    PYTHONPATH=. python3 benchmarks/bench_speed.py            # full run (several minutes)
    PYTHONPATH=. python3 benchmarks/bench_speed.py --quick    # smoke run
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import platform
import pstats
import re
import resource
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

# One BLAS thread (PoseLib and GTSAM run single-threaded; on a shared 2-CPU machine OpenBLAS threads
# make numpy timings erratic). Set OPENBLAS_NUM_THREADS in the environment to override.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import fhgraph  # noqa: E402
from fhgraph.geometry import dlt_homography, eight_point  # noqa: E402
from fhgraph.metrics import epipolar_error, transfer_error  # noqa: E402
from fhgraph.simulate import simulate  # noqa: E402

POSELIB_OPTIONS = {"loss_type": "TRIVIAL", "max_iterations": 100}
SIZES = (400, 1000, 4000, 10_000, 40_000, 100_000)


def _ms(t0: float, t1: float) -> float:
    return 1e3 * (t1 - t0)


def _stats(values) -> dict:
    a = np.asarray(values, float)
    return {"median": float(np.median(a)), "mean": float(a.mean()), "min": float(a.min()),
            "p90": float(np.percentile(a, 90)), "n": int(a.size)}


# -- 1. PoseLib ---------------------------------------------------------------------------------
def poselib_estimate(x1, x2, labels, ids):
    """Linear estimates + PoseLib refinement; returns (F, {id: H}, linear ms, refine ms, info)."""
    import poselib

    t0 = time.perf_counter()
    sel = {k: labels == k for k in ids}
    F0 = eight_point(x1, x2)
    H0 = {k: dlt_homography(x1[m], x2[m]) for k, m in sel.items()}
    t1 = time.perf_counter()
    F, info = poselib.refine_fundamental(x1, x2, F0, POSELIB_OPTIONS)
    H, its = {}, [info["iterations"]]
    for k, m in sel.items():
        H[k], hi = poselib.refine_homography(x1[m], x2[m], H0[k], POSELIB_OPTIONS)
        its.append(hi["iterations"])
    t2 = time.perf_counter()
    return F, H, _ms(t0, t1), _ms(t1, t2), its


def _accuracy(F, H, sc) -> dict:
    return {"F_err_px": epipolar_error(F, sc.x1_true, sc.x2_true),
            "H_err_px": [transfer_error(H[k], sc.x1_true[sc.labels == k], sc.x2_true[sc.labels == k])
                         for k in sorted(H)]}


def bench_poselib(reps: int, seed: int) -> dict:
    """Joint fhgraph vs linear + PoseLib on one 400-match scene, ``reps`` interleaved repetitions."""
    import poselib

    sc = simulate(3, points_per_plane=100, off_plane_points=100, sigma=1.0, rng=seed)
    x1, x2, labels = sc.x1, sc.x2, sc.labels
    ids = sorted(int(k) for k in np.unique(labels[labels >= 0]))

    def run_joint():
        t0 = time.perf_counter()
        r = fhgraph.estimate(x1, x2, labels, method="joint")
        return _ms(t0, time.perf_counter()), r

    def run_separate():
        t0 = time.perf_counter()
        r = fhgraph.estimate(x1, x2, labels, method="separate")
        return _ms(t0, time.perf_counter()), r

    def run_joint_8pt():
        t0 = time.perf_counter()
        r = fhgraph.estimate(x1, x2, labels, method="joint", initial={"F": eight_point(x1, x2)})
        return _ms(t0, time.perf_counter()), r

    runners = {"joint": run_joint, "joint_8pt_init": run_joint_8pt, "separate": run_separate,
               "poselib": lambda: poselib_estimate(x1, x2, labels, ids)}
    for f in runners.values():  # warm-up: first-call costs (imports, GTSAM and PoseLib set-up)
        f()
    t = {"joint": [], "joint_8pt_init": [], "separate": [], "poselib_total": [], "poselib_linear": [],
         "poselib_refine": []}
    _, rj = run_joint()
    _, rs = run_separate()
    floor_passes, floor = framework_floor(rj)
    kernel_passes, kernels = kernel_floor(rj)
    runners["floor"], runners["kernels"] = floor_passes, kernel_passes
    for f in (floor_passes, kernel_passes):
        f()
    t.update(floor=[], kernels=[])
    names = list(runners)
    for rep in range(reps):
        r0 = rep % len(names)
        for name in names[r0:] + names[:r0]:
            out = runners[name]()
            if name == "poselib":
                t["poselib_linear"].append(out[2])
                t["poselib_refine"].append(out[3])
                t["poselib_total"].append(out[2] + out[3])
            elif name in ("floor", "kernels"):
                t[name].append(out)
            else:
                t[name].append(out[0])
    floor["times_ms"], kernels["times_ms"] = _stats(t.pop("floor")), _stats(t.pop("kernels"))
    Fp, Hp, _, _, its = poselib_estimate(x1, x2, labels, ids)
    med = {k: float(np.median(v)) for k, v in t.items()}
    return {
        "n_matches": len(x1), "reps": reps, "seed": seed, "options": POSELIB_OPTIONS,
        "poselib_version": getattr(poselib, "__version__", "?"),
        "times_ms": {k: _stats(v) for k, v in t.items()},
        "ratio_joint_over_poselib_total": med["joint"] / med["poselib_total"],
        "ratio_joint_over_poselib_refine": med["joint"] / med["poselib_refine"],
        "ratio_separate_over_poselib_total": med["separate"] / med["poselib_total"],
        "ratio_joint_8pt_init_over_poselib_total": med["joint_8pt_init"] / med["poselib_total"],
        "ratio_of_minima_joint_over_poselib_total": min(t["joint"]) / min(t["poselib_total"]),
        "ratio_of_minima_joint_over_poselib_refine": min(t["joint"]) / min(t["poselib_refine"]),
        "framework_floor": floor,
        "lower_bound_ms": floor["times_ms"]["median"] + med["poselib_linear"],
        "kernel_floor": kernels,
        "lower_bound_with_kernels_ms": floor["times_ms"]["median"] + med["poselib_linear"]
        + kernels["times_ms"]["median"],
        "iterations": {"joint": rj.iterations, "separate": rs.iterations, "poselib_F_then_H": its},
        "accuracy": {"joint": _accuracy(rj.F, rj.H, sc), "separate": _accuracy(rs.F, rs.H, sc),
                     "poselib": _accuracy(Fp, Hp, sc)},
    }


def framework_floor(result):
    """(timed passes, description): GTSAM's LM machinery alone for the graph of ``result`` (a joint
    estimate); ``passes()`` returns its time in ms (timed interleaved with the estimates).

    Every data factor is replaced by a ``CustomFactor`` on the same keys with the same number of rows
    that does no numerical work (it returns fixed arrays); the gauge factor is kept. The time of the
    passes a solve of ``result.iterations`` iterations makes (iterations + 1 error evaluations of the
    graph, and per iteration one linearization, one elimination and one retraction) is a lower
    bound of any solve in this design: Python ``CustomFactor`` callbacks driven by GTSAM's LM.
    """
    import gtsam

    st = result._state
    problem, values = st.problem, st.problem.values(st.params)
    real = problem.graph()
    rng = np.random.default_rng(0)
    graph = gtsam.NonlinearFactorGraph()
    for i in range(real.size()):
        f = real.at(i)
        if not isinstance(f, gtsam.CustomFactor):
            graph.add(f)
            continue
        keys, m = list(f.keys()), f.dim()
        dims = [2 if k == problem.keys.e else len(values.atVector(k)) for k in keys]
        blocks, r = [rng.normal(size=(m, d)) for d in dims], rng.normal(size=m) * 1e-3

        def err(this, vals, H, blocks=blocks, r=r):
            if H is not None:
                for j, B in enumerate(blocks):
                    H[j] = B
            return r

        graph.add(gtsam.CustomFactor(f.noiseModel(), keys, err))
    its = max(int(result.iterations), 1)

    def passes():
        t0 = time.perf_counter()
        for _ in range(its + 1):
            graph.error(values)
        for _ in range(its):
            delta = graph.linearize(values).optimize()
            values.retract(delta)
        return _ms(t0, time.perf_counter())

    return passes, {"iterations": its, "factors": real.size()}


def kernel_floor(result):
    """(timed passes, description): the numpy work alone that the solve of ``result`` (a joint
    estimate) needs in its callbacks, outside GTSAM: iterations + 1 evaluations of the Sampson
    residuals of every data term and one linearization per iteration (the stacked plane term, and
    the chain rule to every factor's tangent space, one product per factor). Caches are cleared
    before each evaluation, as a new step would. With :func:`framework_floor` and the linear estimates, it bounds
    from below what this design can reach with these kernels: Python factors and GTSAM's LM."""
    st = result._state
    problem, params = st.problem, st.params
    values = problem.values(params)
    terms = problem.terms()
    model = problem.model
    Fn, Hn = problem.FH(params)
    Hs = np.array(Hn)
    its = max(int(result.iterations), 1)
    epi = terms.get("off")
    ks, planes = terms["planes"][0]  # 400 matches: one group of all planes
    assert len(terms["planes"]) == 1 and ks == list(range(len(Hn)))
    F_Dt = model.F_lin(values, True)[1]
    u = values.atUnit3(problem.keys.e)
    H_Dt = [model.H_Dt(u, u.point3(), values.atVector(problem.keys.v(k))) for k in range(len(Hn))]

    def clear():
        for t in (epi, planes):
            if t is not None:
                t._last = None

    def passes():
        t0 = time.perf_counter()
        for _ in range(its + 1):
            clear()
            if epi is not None:
                epi.residuals(Fn)
            if planes is not None:
                planes.residuals(Hs)
        for _ in range(its):
            clear()
            if epi is not None:
                _, J = epi.linearize(Fn)
                F_Dt @ J
            if planes is not None:
                _, J = planes.linearize(Hs)
                for Dt, sl in zip(H_Dt, planes.slices):
                    Dt @ J[:, :, sl].transpose(1, 0, 2).reshape(9, -1)
        return _ms(t0, time.perf_counter())

    return passes, {"iterations": its}


# -- 2. Table I ---------------------------------------------------------------------------------
def bench_table1(scenes: int, seed: int, inner: int = 3) -> dict:
    """Reduced over full parameterization, 1-4 planes, ``scenes`` scenes each, best of ``inner``."""
    out = {}
    sc = simulate(2, sigma=1.0, rng=seed)
    for p in ("reduced", "full"):  # warm-up
        fhgraph.estimate(sc.x1, sc.x2, sc.labels, parameterization=p)
    for n in (1, 2, 3, 4):
        t = {"reduced": [], "full": []}
        its = {"reduced": [], "full": []}
        dcost, skipped = [], 0
        for i in range(scenes):
            sc = simulate(n, sigma=1.0, rng=np.random.default_rng([seed, n, i]))
            order = ("reduced", "full") if i % 2 == 0 else ("full", "reduced")
            best = {p: np.inf for p in order}
            res = {}
            try:
                for _ in range(inner):
                    for p in order:
                        t0 = time.perf_counter()
                        res[p] = fhgraph.estimate(sc.x1, sc.x2, sc.labels, parameterization=p)
                        best[p] = min(best[p], _ms(t0, time.perf_counter()))
            except fhgraph.DegenerateError:
                skipped += 1
                continue
            for p in order:
                t[p].append(best[p])
                its[p].append(res[p].iterations)
            dcost.append(abs(res["reduced"].final_cost - res["full"].final_cost) / res["full"].final_cost)
        tr, tf = np.array(t["reduced"]), np.array(t["full"])
        ir, if_ = np.array(its["reduced"], float), np.array(its["full"], float)
        out[n] = {
            "scenes": len(tr), "skipped_degenerate": skipped,
            "reduced_ms": _stats(tr), "full_ms": _stats(tf),
            "median_ratio": float(np.median(tr / tf)),
            "ratio_of_medians": float(np.median(tr) / np.median(tf)),
            "iterations_mean": {"reduced": float(ir.mean()), "full": float(if_.mean())},
            "median_ratio_per_iteration": float(np.median((tr / np.maximum(ir, 1)) / (tf / np.maximum(if_, 1)))),
            "median_rel_cost_difference": float(np.median(dcost)),
        }
    return out


# -- 3. scaling (worker runs in a subprocess) ----------------------------------------------------
def _status_kib(key: str) -> int:
    with open("/proc/self/status") as f:
        return int(re.search(rf"^{key}:\s+(\d+)", f.read(), re.M).group(1))


def scaling_worker(n: int, reps: int, seed: int, mode: str, traced: bool) -> dict:
    """One size: peak memory of the first estimate, then ``reps`` timed estimates (subprocess).

    mode "default": ``fhgraph.estimate(x1, x2, labels)``; mode "eight_point_init": the same with
    ``initial={"F": eight_point(x1, x2)}`` (the 8-point call is inside the timed region), which skips
    the plane-plus-parallax candidates of the default initialization.
    """
    per = n // 4
    sc = simulate(3, points_per_plane=per, off_plane_points=n - 3 * per, sigma=1.0, rng=seed)
    small = simulate(3, points_per_plane=100, off_plane_points=100, sigma=1.0, rng=seed)

    def run(s):
        init = {"F": eight_point(s.x1, s.x2)} if mode == "eight_point_init" else None
        return fhgraph.estimate(s.x1, s.x2, s.labels, initial=init)

    run(small)  # warm-up at 400 matches
    rss0 = _status_kib("VmRSS")
    maxrss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    hwm_reset = True
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        hwm_reset = False
    t0 = time.perf_counter()
    r = run(sc)
    first = _ms(t0, time.perf_counter())
    hwm = _status_kib("VmHWM")
    maxrss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    times = [first]
    ids = sorted(int(k) for k in np.unique(sc.labels[sc.labels >= 0]))
    lin, ref = [], []
    for _ in range(max(reps - 1, 1)):
        if reps > 1:
            t0 = time.perf_counter()
            run(sc)
            times.append(_ms(t0, time.perf_counter()))
        if mode == "default":  # PoseLib on the same matches, interleaved
            _, _, t_lin, t_ref, _ = poselib_estimate(sc.x1, sc.x2, sc.labels, ids)
            lin.append(t_lin)
            ref.append(t_ref)
    traced_peak = None
    if traced:
        tracemalloc.start()
        run(sc)
        traced_peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
    return {
        "n": len(sc.x1), "mode": mode, "reps": len(times), "time_ms": _stats(times), "iterations": r.iterations,
        "status": str(r.status),
        "peak_rss_delta_mib": (hwm - rss0) / 1024 if hwm_reset else None,
        "maxrss_delta_mib": (maxrss1 - maxrss0) / 1024,
        "rss_before_mib": rss0 / 1024,
        "tracemalloc_peak_mib": traced_peak,
        "F_err_px": epipolar_error(r.F, sc.x1_true, sc.x2_true),
        "final_cost": r.final_cost,
        "poselib_linear_ms": _stats(lin) if lin else None,
        "poselib_refine_ms": _stats(ref) if ref else None,
    }


def _mem_available_bytes() -> float:
    with open("/proc/meminfo") as f:
        return 1024.0 * int(re.search(r"^MemAvailable:\s+(\d+)", f.read(), re.M).group(1))


def _extrapolate(rows: list, n: int, key, floor: float = 1e-3) -> float | None:
    """Power-law extrapolation of key(row) to size n from the two largest measured rows; values below
    ``floor`` (the resolution of the measurement) count as ``floor``."""
    if len(rows) < 2:
        return None
    (n0, y0), (n1, y1) = [(r["n"], max(key(r), floor)) for r in rows[-2:]]
    b = np.log(y1 / y0) / np.log(n1 / n0)
    return float(y1 * (n / n1) ** max(b, 1.0))


def bench_scaling(sizes, seed: int, modes=("default", "eight_point_init"), budget_s: float = 10.0) -> dict:
    """Each (mode, N) in a subprocess, sizes ascending.

    Before each size its time and peak RSS are extrapolated from the two largest measured sizes (power
    law, exponent at least 1); a size whose predicted peak exceeds a quarter of the available memory
    is not run (recorded with the prediction), and the repetitions are chosen to take about
    ``budget_s`` seconds.
    """
    out = {"rows": [], "skipped": [], "slope_log_time_vs_log_N": {}}
    for mode in modes:
        done = []
        for n in sorted(sizes):
            t_pred = _extrapolate(done, n, lambda r: r["time_ms"]["median"])
            # peak RSS grows in pages and allocator arenas: below 1 MiB it is no basis for a power law
            m_pred = _extrapolate(done, n, lambda r: r["peak_rss_delta_mib"] or r["maxrss_delta_mib"], floor=1.0)
            avail = _mem_available_bytes() / 2**20
            if m_pred is not None and m_pred > 0.25 * avail:
                out["skipped"].append({"n": n, "mode": mode, "predicted_ms": t_pred, "predicted_peak_mib": m_pred,
                                       "reason": f"predicted peak RSS {m_pred / 1024:.1f} GiB > 1/4 of the "
                                                 f"{avail / 1024:.1f} GiB available"})
                print(f"  {mode} N={n}: skipped ({out['skipped'][-1]['reason']})", flush=True)
                continue
            reps = int(np.clip(1e3 * budget_s / t_pred, 3, 30)) if t_pred else 30
            traced = True
            if t_pred and t_pred > 1e3 * budget_s:
                reps, traced = 1, False
            cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(n), "--reps", str(reps),
                   "--seed", str(seed), "--mode", mode] + ([] if traced else ["--no-tracemalloc"])
            env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
            proc = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env)
            row = json.loads(proc.stdout.strip().splitlines()[-1])
            done.append(row)
            out["rows"].append(row)
            print(f"  {mode} N={n}: {row['time_ms']['median']:.1f} ms, peak RSS +{row['peak_rss_delta_mib']:.1f} MiB",
                  flush=True)
        n = np.array([r["n"] for r in done], float)
        t = np.array([r["time_ms"]["median"] for r in done])
        fit = {}
        if len(n) >= 2:
            fit["all"] = float(np.polyfit(np.log(n), np.log(t), 1)[0])
        big = n >= 4000
        if big.sum() >= 2:
            fit["N>=4000"] = float(np.polyfit(np.log(n[big]), np.log(t[big]), 1)[0])
        out["slope_log_time_vs_log_N"][mode] = fit
    return out


def plot_scaling(scaling: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.4))
    names = {"default": "estimate(...) (default init)", "eight_point_init": "estimate(..., initial={'F': 8-point})"}
    for mode, marker in (("default", "o"), ("eight_point_init", "s")):
        rows = [r for r in scaling["rows"] if r["mode"] == mode]
        if not rows:
            continue
        n = np.array([r["n"] for r in rows], float)
        t = np.array([r["time_ms"]["median"] for r in rows])
        slope = scaling["slope_log_time_vs_log_N"][mode].get("all", float("nan"))
        a1.loglog(n, t, marker + "-", label=f"{names[mode]}: slope {slope:.2f}")
        a2.loglog(n, [max(r["peak_rss_delta_mib"] or np.nan, 1e-2) for r in rows], marker + "-",
                  label=f"{names[mode]}: peak RSS")
        tm = [(r["n"], r["tracemalloc_peak_mib"]) for r in rows if r["tracemalloc_peak_mib"] is not None]
        if tm:
            a2.loglog(*zip(*tm), marker + ":", alpha=0.6, label=f"{mode}: tracemalloc peak")
    rows = [r for r in scaling["rows"] if r["mode"] == "eight_point_init"] or scaling["rows"]
    n = np.array([r["n"] for r in rows], float)
    t = np.array([r["time_ms"]["median"] for r in rows])
    a1.loglog(n, t[-1] * n / n[-1], ":", color="gray", label="slope 1 (linear)")
    a1.set_xlabel("matches N (3 planes of N/4 + N/4 off-plane)")
    a1.set_ylabel("time [ms]")
    a2.set_xlabel("matches N")
    a2.set_ylabel("memory of one estimate [MiB]")
    for a in (a1, a2):
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=7)
    fig.suptitle("fhgraph.estimate(method='joint'): time and peak memory vs N")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# -- profile ------------------------------------------------------------------------------------
PHASES = [  # (label, function name, file fragment) - cumulative times of these functions
    ("estimate (total)", "estimate", "api.py"),
    ("input checks + plane checks", "_check_planes", "refine.py"),
    ("dlt_homography (linear H)", "dlt_homography", "linear.py"),
    ("_initial_F (8-point + plane-parallax candidates)", "_initial_F", "refine.py"),
    ("  plane_parallax_F (3 calls, full SVD of (N - n_k) x 3)", "plane_parallax_F", "linear.py"),
    ("  eight_point", "eight_point", "linear.py"),
    ("algorithm1", "algorithm1", "parameterization.py"),
    ("PairProblem.graph (factor building)", "graph", "problem.py"),
    ("solve (GTSAM LM incl. Python callbacks)", "solve", "solve.py"),
    ("  LevenbergMarquardtOptimizer.optimize", "optimize", "~"),
    ("  _epipolar_error callbacks", "_epipolar_error", "factors.py"),
    ("  _homography_error callbacks", "_homography_error", "factors.py"),
    ("    Sampson terms: linearize (both kinds)", "linearize", "sampson.py"),
    ("    Sampson terms: residuals (both kinds)", "residuals", "sampson.py"),
    ("  _linear_error (gauge) callbacks", "_linear_error", "factors.py"),
    ("result (pixel F, H, costs and residuals)", "_result", "refine.py"),
]


def profile_joint(calls: int, seed: int) -> dict:
    """cProfile of ``calls`` joint estimates of the 400-match scene."""
    sc = simulate(3, points_per_plane=100, off_plane_points=100, sigma=1.0, rng=seed)
    fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(calls):
        fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    prof.disable()
    st = pstats.Stats(prof)
    total = None
    phases = []
    for label, name, frag in PHASES:
        if frag == "~":  # a C++ builtin: cProfile names it "<built-in method ...name>" in file "~"
            hits = [(v[1], v[2], v[3]) for (fn, _, fname), v in st.stats.items() if fn == "~" and name in fname]
        else:
            hits = [(v[1], v[2], v[3]) for (fn, _, fname), v in st.stats.items() if fname == name and frag in fn]
        if not hits:
            continue
        ncalls, tt, ct = (sum(h[i] for h in hits) for i in range(3))
        if total is None:
            total = ct
        phases.append({"phase": label, "calls_per_estimate": ncalls / calls, "ms_per_estimate": 1e3 * ct / calls,
                       "self_ms_per_estimate": 1e3 * tt / calls, "percent": 100 * ct / total})
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(20)
    text = buf.getvalue()
    text = text[text.find("   ncalls"):]
    return {"calls": calls, "phases": phases, "top_by_tottime": text}


# -- output -------------------------------------------------------------------------------------
def _version(dist: str) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(dist)
    except PackageNotFoundError:
        return "?"


def meta() -> dict:
    cpu = "?"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = re.search(r"model name\s*:\s*(.*)", f.read()).group(1)
    except (OSError, AttributeError):
        pass
    import poselib

    return {"date": time.strftime("%Y-%m-%d %H:%M:%S"), "python": platform.python_version(),
            "platform": platform.platform(), "cpu": cpu, "cpus": os.cpu_count(),
            "loadavg_at_start": os.getloadavg(), "numpy": np.__version__,
            "gtsam": _version("gtsam"), "poselib": getattr(poselib, "__version__", _version("poselib")),
            "fhgraph": fhgraph.__version__, "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS")}


def markdown(res: dict) -> str:
    m = res["meta"]
    L = ["# fhgraph speed benchmark", "",
         f"{m['date']}, {m['cpu']} ({m['cpus']} CPUs, load average at start "
         f"{', '.join(f'{x:.2f}' for x in m['loadavg_at_start'])}), Python {m['python']}, numpy {m['numpy']}, "
         f"gtsam {m['gtsam']}, poselib {m['poselib']}, OPENBLAS_NUM_THREADS={m['OPENBLAS_NUM_THREADS']}. "
         "Times are wall clock, milliseconds. The machine is shared with other work, so single timings "
         "are noisy; medians of interleaved runs are the numbers to compare.", ""]
    p = res.get("poselib")
    if p:
        L += [f"## 1. Joint estimate vs PoseLib ({p['n_matches']} matches: 3 planes x 100 + 100 off-plane, "
              f"sigma 1 px, {p['reps']} interleaved repetitions)", "",
              "| what | median ms | mean ms | min ms | p90 ms |", "|:---|---:|---:|---:|---:|"]
        names = {"joint": "fhgraph.estimate(method='joint'), whole call",
                 "joint_8pt_init": "fhgraph.estimate(method='joint', initial={'F': eight_point(x1, x2)}), "
                                   "8-point timed",
                 "separate": "fhgraph.estimate(method='separate'), whole call",
                 "poselib_total": "PoseLib: linear estimates + refine_fundamental + 3 refine_homography",
                 "poselib_linear": "  of which linear estimates (eight_point + 3 dlt_homography, numpy)",
                 "poselib_refine": "  of which PoseLib C++ refinement only"}
        for k, label in names.items():
            s = p["times_ms"][k]
            L.append(f"| {label} | {s['median']:.3f} | {s['mean']:.3f} | {s['min']:.3f} | {s['p90']:.3f} |")
        acc = p["accuracy"]
        L += ["", f"- ratio joint / PoseLib (incl. linear estimates): **{p['ratio_joint_over_poselib_total']:.1f}x**",
              f"- ratio joint / PoseLib refinement only: **{p['ratio_joint_over_poselib_refine']:.1f}x**",
              f"- the same two ratios from the minimum times (least disturbed by other load): "
              f"{p['ratio_of_minima_joint_over_poselib_total']:.1f}x and "
              f"{p['ratio_of_minima_joint_over_poselib_refine']:.1f}x",
              f"- ratio joint with 8-point initial F / PoseLib (incl. linear): "
              f"{p['ratio_joint_8pt_init_over_poselib_total']:.1f}x",
              f"- ratio fhgraph separate / PoseLib (incl. linear): {p['ratio_separate_over_poselib_total']:.1f}x",
              f"- **lower bound of this design**: GTSAM's LM machinery alone, for the same graph with Python "
              f"factors that do no numerical work ({p['framework_floor']['factors']} factors, the passes of "
              f"{p['framework_floor']['iterations']} iterations), takes "
              f"{p['framework_floor']['times_ms']['median']:.3f} ms (median); with the numpy linear estimates "
              f"({p['times_ms']['poselib_linear']['median']:.3f} ms) that is {p['lower_bound_ms']:.3f} ms before "
              "any Sampson residual, Algorithm 1 or graph building, "
              f"{p['lower_bound_ms'] / p['times_ms']['poselib_refine']['median']:.1f}x PoseLib's C++ refinement",
              f"- with the numpy work of the residual callbacks alone (the Sampson kernels and the chain rule "
              f"of {p['kernel_floor']['iterations'] + 1} evaluations and {p['kernel_floor']['iterations']} "
              f"linearizations, outside GTSAM: {p['kernel_floor']['times_ms']['median']:.3f} ms) the bound is "
              f"{p['lower_bound_with_kernels_ms']:.3f} ms, "
              f"{p['lower_bound_with_kernels_ms'] / p['times_ms']['poselib_refine']['median']:.1f}x PoseLib's "
              "refinement, still without input checks, Algorithm 1, graph building or results",
              f"- iterations: joint {p['iterations']['joint']}, separate {p['iterations']['separate']}, "
              f"PoseLib F then H_k {p['iterations']['poselib_F_then_H']}",
              "- accuracy on the true points (eq. 18 F error; eq. 17 H errors), pixels: " + "; ".join(
                  f"{k} F {v['F_err_px']:.4f}, H {', '.join(f'{h:.4f}' for h in v['H_err_px'])}"
                  for k, v in acc.items()),
              "- note: PoseLib's refine_homography minimizes the one-sided transfer error, fhgraph the "
              "Sampson error (15); its refine_fundamental minimizes the Sampson error (14) like "
              "fhgraph's separate F.", ""]
    t1 = res.get("table1")
    if t1:
        L += ["## 2. Table I: joint estimate time, reduced (eqs. 7, 9) / full (eqs. 3, 4)", "",
              f"20 points per plane + 20 off-plane, sigma 1 px, {next(iter(t1.values()))['scenes']} scenes per "
              "column, best of 3 runs per scene and parameterization, interleaved.", "",
              "| planes | 1 | 2 | 3 | 4 |", "|:---|---:|---:|---:|---:|"]
        ns = sorted(t1, key=int)
        rowdefs = [("paper (Table I)", lambda n: {1: "0.7937", 2: "0.8146", 3: "0.8323", 4: "0.8413"}[int(n)]),
                   ("median of per-scene ratios", lambda n: f"{t1[n]['median_ratio']:.3f}"),
                   ("ratio of median times", lambda n: f"{t1[n]['ratio_of_medians']:.3f}"),
                   ("median per-iteration ratio", lambda n: f"{t1[n]['median_ratio_per_iteration']:.3f}"),
                   ("median time reduced [ms]", lambda n: f"{t1[n]['reduced_ms']['median']:.2f}"),
                   ("median time full [ms]", lambda n: f"{t1[n]['full_ms']['median']:.2f}"),
                   ("mean iterations reduced", lambda n: f"{t1[n]['iterations_mean']['reduced']:.2f}"),
                   ("mean iterations full", lambda n: f"{t1[n]['iterations_mean']['full']:.2f}"),
                   ("median rel. final-cost difference", lambda n: f"{t1[n]['median_rel_cost_difference']:.1e}"),
                   ("degenerate scenes skipped", lambda n: str(t1[n]["skipped_degenerate"]))]
        for label, f in rowdefs:
            L.append(f"| {label} | " + " | ".join(f(n) for n in ns) + " |")
        L.append("")
    sc = res.get("scaling")
    if sc:
        L += ["## 3. Scaling of the joint estimate (3 planes of N/4 points + N/4 off-plane, sigma 1 px)", "",
              "Each (mode, N) in a fresh subprocess. default = `fhgraph.estimate(x1, x2, labels)`; "
              "eight_point_init = `fhgraph.estimate(x1, x2, labels, initial={'F': eight_point(x1, x2)})` "
              "with the 8-point call timed (skips the plane-plus-parallax F candidates of the default "
              "initialization; where the two modes agree, that initialization costs no more than the 8-point F). "
              "Peak RSS = VmHWM (reset before the call) - VmRSS before the call; maxrss = getrusage "
              "increase (0 when the process peak was set earlier, e.g. by simulate); tracemalloc = peak "
              "of traced Python/numpy allocations (separate call; '-' = not run).", "",
              "PoseLib (default mode only, interleaved with the estimates): its C++ refinement started from "
              "the numpy linear estimates, as in section 1; x = the joint estimate's median time over it, "
              "without and with the linear estimates counted on PoseLib's side.", "",
              "| mode | N | median ms | min ms | reps | iterations | ms per 1000 matches | peak RSS MiB | "
              "maxrss MiB | tracemalloc MiB | F err px | PoseLib refine ms | x refine | x refine + linear |",
              "|:---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in sc["rows"]:
            pr = r["peak_rss_delta_mib"]
            tm = r["tracemalloc_peak_mib"]
            pl = ""
            if r.get("poselib_refine_ms"):
                t, ref, lin = r["time_ms"]["median"], r["poselib_refine_ms"]["median"], r["poselib_linear_ms"]["median"]
                pl = f"{ref:.1f} | {t / ref:.1f} | {t / (ref + lin):.1f}"
            else:
                pl = "- | - | -"
            L.append(f"| {r['mode']} | {r['n']} | {r['time_ms']['median']:.1f} | {r['time_ms']['min']:.1f} | "
                     f"{r['reps']} | {r['iterations']} | {1e3 * r['time_ms']['median'] / r['n']:.2f} | "
                     f"{'n/a' if pr is None else f'{pr:.1f}'} | {r['maxrss_delta_mib']:.1f} | "
                     f"{'-' if tm is None else f'{tm:.1f}'} | {r['F_err_px']:.4f} | {pl} |")
        for k in sc["skipped"]:
            L.append(f"| {k['mode']} | {k['n']} | not run: {k['reason']}; extrapolated time "
                     f"~{k['predicted_ms'] / 1e3:.0f} s | | | | | | | | | | | |")
        L += [""] + [f"Fitted slope of log(time) vs log(N), {mode}: " + ", ".join(
            f"{k}: **{v:.2f}**" for k, v in fit.items()) for mode, fit in sc["slope_log_time_vs_log_N"].items()]
        L += ["", "![scaling](speed_scaling.png)", ""]
    pr = res.get("profile")
    if pr:
        L += [f"## Profile of the joint estimate (400 matches, cProfile, {pr['calls']} calls)", "",
              "cProfile adds overhead to every Python call, so the Python parts are inflated "
              "relative to the C++ parts.", "",
              "| phase | calls per estimate | ms per estimate (cumulative) | self ms | % of estimate |",
              "|:---|---:|---:|---:|---:|"]
        for ph in pr["phases"]:
            L.append(f"| {ph['phase']} | {ph['calls_per_estimate']:.1f} | {ph['ms_per_estimate']:.3f} | "
                     f"{ph['self_ms_per_estimate']:.3f} | {ph['percent']:.1f} |")
        L += ["", "Top 20 functions by own time:", "", "```", pr["top_by_tottime"].rstrip(), "```", ""]
    return "\n".join(L)


def main(argv=None) -> dict:
    """Run the benchmarks and write speed.md / speed.json / speed_scaling.png into ``--out``."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reps", type=int, default=50, help="repetitions of the PoseLib comparison")
    ap.add_argument("--scenes", type=int, default=200, help="scenes per number of planes for Table I")
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES), help="N for the scaling run")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results")
    ap.add_argument("--quick", action="store_true", help="smoke run: few repetitions, small sizes")
    ap.add_argument("--only", nargs="+", choices=("poselib", "table1", "scaling", "profile"), default=None)
    ap.add_argument("--worker", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--mode", default="default", choices=("default", "eight_point_init"), help=argparse.SUPPRESS)
    ap.add_argument("--no-tracemalloc", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker is not None:
        print(json.dumps(scaling_worker(args.worker, args.reps, args.seed, args.mode, not args.no_tracemalloc)))
        return {}
    if args.quick:
        args.reps, args.scenes, args.sizes = 5, 5, [400, 1000]
    parts = set(args.only or ("poselib", "table1", "scaling", "profile"))
    res = {"meta": meta()}
    if "poselib" in parts:
        print("PoseLib comparison ...", flush=True)
        res["poselib"] = bench_poselib(args.reps, args.seed)
    if "table1" in parts:
        print("Table I ...", flush=True)
        res["table1"] = bench_table1(args.scenes, args.seed)
    if "scaling" in parts:
        print("scaling ...", flush=True)
        res["scaling"] = bench_scaling(args.sizes, args.seed)
    slow = "poselib" in res and res["poselib"]["ratio_joint_over_poselib_total"] > 2.0
    if "profile" in parts and (slow or args.only):
        print("profile ...", flush=True)
        res["profile"] = profile_joint(10 if args.quick else 100, args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "speed.json").write_text(json.dumps(res, indent=1, default=str))
    if "scaling" in res:
        plot_scaling(res["scaling"], args.out / "speed_scaling.png")
    md = markdown(res)
    (args.out / "speed.md").write_text(md)
    print(md)
    return res


if __name__ == "__main__":
    main()
