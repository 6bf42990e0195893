"""Many view pairs in one graph (:class:`fhgraph.ViewGraph`): covariance calibration, scaling, batches.

Three measurements (and a diagnostic, 2b); times are wall clock (``time.perf_counter``) in seconds or milliseconds, memory
in MiB, image quantities in pixels; sigma = 1 px everywhere.

1. **Calibration Monte Carlo.** One fixed noise-free sequence, ``simulate_sequence(4, 2,
   points_per_plane=30, off_plane_points=30, step_degrees=15, sigma=0, rng=seed)``, gets ``--draws``
   fresh N(0, 1 px^2) noise draws (``SequenceScene.with_noise``). Each draw is put into the all-pairs
   :class:`fhgraph.ViewGraph` (6 pairs, every point a track seen in all 4 views) and optimized
   four ways: ``link=False`` ("unlinked", the per-pair estimates), ``links=("homography",)`` with
   ``weighting="none"``, ``"split"`` and ``"track"``. For the probe pairs (i, j) and both planes k,
   a few noise-free points x of plane k in view i are transferred, y = pi(H_k x), and compared with
   the true points of view j (x_true[j] = H_k,true x exactly), e = y - x_true[j]; the prediction
   C = ``result.pairs[(i, j)].covariance_transfer(k, x)`` (first order, px^2) is taken per draw.
   Per probe point, over the draws:

   * trace ratio = trace E[e e^T] / trace mean(C) (mean squared error around the truth, so bias
     counts; "sample" uses the covariance of y around its mean instead);
   * NEES = mean of e^T C^-1 e (the draw's own C): 2 for an honest 2-dof prediction, with a 95 %
     band of 2 +- 1.96 * 2 / sqrt(draws) for one point (the points of one draw are correlated).

   A ratio above 1 / NEES above 2 means the predicted covariance is too small (overconfident). Also
   per variant the transfer error of eq. (17) (RMS of d(x_true[j], H_k x_true[i]) over all plane
   points) and the epipolar error of eq. (18), averaged over the 6 pairs (and planes) and the draws,
   and, per linked variant, the empirical MSE and the predicted variance relative to "unlinked" (the
   real accuracy gain of linking against the claimed one). The same draws are also solved with
   tighter composition links (``link_sigma`` in ``link_sigma_sweep``, every weighting).

2. **Time and memory vs the number of pairs.** Modes: "linked" = ``ViewGraph.optimize(
   links=("homography",))``, "unlinked" = ``ViewGraph.optimize(links=())``, "per_pair" = a loop of
   ``fhgraph.estimate`` over the same pairs (results kept). Sequences: (a) all pairs of
   ``simulate_sequence(V, 2, step_degrees=5, sigma=1)`` for V = 3 ... 11 (V (V - 1) / 2 pairs, about
   V^3 / 3 composition links); (b) "chain3": the first V views of one ``simulate_sequence(50, 2,
   step_degrees=1.5, sigma=1)``, each view paired with its next 3 neighbours ((v, v+1), (v, v+2),
   (v, v+3); 3 V - 6 pairs, about 6 links per view, so the graph is banded), V = 10 ... 50. In each
   of ``rounds`` rounds over all configurations (so that a burst of other load on the shared machine
   spoils a few timings of many configurations, not all of one), each (sequence, V, mode) runs in a
   fresh subprocess (warmed up on a 3-view graph): in the first round the first call gives the peak
   RSS increase (VmHWM, reset through /proc/self/clear_refs just before, minus VmRSS before), and a
   separate call under ``tracemalloc`` the peak of the Python/numpy allocations (GTSAM's C++
   allocations are not traced); in every round up to ``reps`` calls (within ``budget_s``) give wall
   and CPU (``time.process_time``) times, pooled over the rounds. Fitted on the minimum times (the
   least disturbed by other load): slope of log(time) vs log(pairs) and a straight line
   time = a + b * pairs (b: ms per extra pair).
   For "linked" also: the LM iterations; the iterations after which the cost is within 1e-8
   (relative) of its final value; the CPU time of the linked LM per iteration and pair, (linked -
   per_pair) / (iterations x pairs); the parts of one LM iteration timed directly on the solved graph
   (linearize, linear solve, error; best of 5); and the time of one ``covariance_transfer`` query on
   the linked result (it builds ``gtsam.Marginals`` of the whole graph).

2b. **GTSAM's optimizer with Python factors.** One Gauss-Newton iteration run by
   ``gtsam.GaussNewtonOptimizer`` against the same step driven from Python (``graph.linearize``,
   ``GaussianFactorGraph.optimize``, ``Values.retract``, ``graph.error``), CPU time: for M trivial
   ``CustomFactor`` s (with a check whether the callbacks get the caller's ``Values`` object or a
   copy) and for the linked chain3 graphs at their solution.

3. **estimate_many.** ``--many`` independent pairs (``simulate(1 + t % 3, sigma=1, rng=(seed, t))``,
   20 points per plane and 20 off-plane) with executor None, ``ProcessPoolExecutor(1)`` and
   ``ProcessPoolExecutor(2)`` (pool start-up and shut-down inside the timed region), ``many_reps``
   rounds in rotating order: median wall time, CPU time (this process plus the pool's workers), and
   the largest difference of F, H_k, e2 (entries, unit-norm matrices) and final cost from the serial
   results, which must be below 1e-12 (and the same LM iteration counts).

Finally (full run) a cProfile of one linked optimize of the 50-view chain, by phase.

Results: ``benchmarks/results/viewgraph.md``, ``viewgraph.json`` and ``viewgraph_scaling.png``. Run
from the repository root::

    PYTHONPATH=. python3 benchmarks/bench_viewgraph.py           # full run (15-25 minutes)
    PYTHONPATH=. python3 benchmarks/bench_viewgraph.py --quick   # < 1 minute, results to a temp dir
    PYTHONPATH=. python3 benchmarks/bench_viewgraph.py --smoke   # a few seconds (the smoke test)
    PYTHONPATH=. python3 benchmarks/bench_viewgraph.py --only scaling many   # re-measure parts, merged
    PYTHONPATH=. python3 benchmarks/bench_viewgraph.py --render benchmarks/results/viewgraph.json

``--only`` keeps the other parts of an existing ``viewgraph.json`` of the same kind of run (full,
quick or smoke) and notes the re-measured parts in the header; ``--render`` only rewrites the
Markdown and the plot from a saved JSON.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import os
import platform
import re
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path

# One BLAS thread: GTSAM runs single-threaded and the 2-CPU machine is shared; OpenBLAS threads make
# numpy timings erratic. Set OPENBLAS_NUM_THREADS in the environment to override.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import gtsam  # noqa: E402
import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import fhgraph  # noqa: E402
from fhgraph.metrics import epipolar_error, transfer_error  # noqa: E402
from fhgraph.simulate import simulate, simulate_sequence  # noqa: E402

SIGMA = 1.0
VARIANTS = {  # name -> ViewGraph.optimize keyword arguments (the three compared in the verdict)
    "unlinked": {"links": ()},
    "linked_none": {"links": ("homography",), "weighting": "none"},
    "linked_split": {"links": ("homography",), "weighting": "split"},
    "linked_track": {"links": ("homography",), "weighting": "track"},
}
MODES = ("per_pair", "unlinked", "linked")


def calibration_variants(link_sigma_sweep) -> dict:
    """VARIANTS plus, per swept link_sigma, the linked ones with that link_sigma."""
    out = dict(VARIANTS)
    for ls in link_sigma_sweep:
        for w in ("none", "split", "track"):
            out[f"linked_{w}_ls{ls:g}"] = {"links": ("homography",), "weighting": w, "link_sigma": ls}
    return out
CONVERGED_REL = 1e-8  # "useful" LM iterations: until the cost is within this fraction of its final value


@dataclass(frozen=True)
class Config:
    """Sizes of one run (full, quick or smoke)."""

    draws: int = 200  # noise draws of the calibration Monte Carlo
    probe_pairs: tuple = ((0, 1), (1, 2), (0, 3))
    probe_points: int = 5  # noise-free plane points per (pair, plane) probe
    all_pairs_views: tuple = (3, 4, 5, 6, 7, 8, 9, 10, 11)
    chain_views: tuple = (10, 20, 30, 40, 50)
    chain_total: int = 50  # views of the simulated chain sequence (prefixes are used)
    rounds: int = 3  # rounds over all (sequence, V, mode) configurations
    reps: int = 2  # timed calls per (sequence, V, mode) and round, at most
    budget_s: float = 12.0  # time budget of the timed calls of one (sequence, V, mode) in one round
    subprocess: bool = True  # each (sequence, V, mode) in a fresh process (else in this one)
    tracemalloc: bool = True
    many: int = 1000  # pairs for estimate_many
    pool_sizes: tuple = (1, 2)
    many_reps: int = 3  # rounds of estimate_many (executors in rotating order; medians reported)
    link_sigma_sweep: tuple = (0.1, 0.01)  # extra calibration variants with tighter composition links, px
    profile: bool = True  # cProfile of the linked 50-view chain
    overhead_factors: tuple = (100, 400, 1600)  # trivial CustomFactors for the GTSAM-optimizer overhead test
    overhead_chain_views: tuple = (10, 20, 30, 40, 50)  # linked chains for the same test


FULL = Config()
QUICK = Config(draws=30, all_pairs_views=(3, 5, 7), chain_views=(10, 20), chain_total=20, rounds=1, reps=1,
               budget_s=2.0, tracemalloc=False, many=150, many_reps=1, link_sigma_sweep=(),
               profile=False, overhead_factors=(100, 400), overhead_chain_views=(10,))
SMOKE = Config(draws=2, probe_pairs=((0, 1),), probe_points=3, all_pairs_views=(3,), chain_views=(5,), chain_total=5,
               rounds=1, reps=1, budget_s=0.5, subprocess=False, tracemalloc=False, many=8, many_reps=1,
               link_sigma_sweep=(), profile=False, overhead_factors=(50, 100), overhead_chain_views=())


def _stats(values) -> dict:
    a = np.asarray(values, float)
    return {"median": float(np.median(a)), "mean": float(a.mean()), "min": float(a.min()),
            "max": float(a.max()), "n": int(a.size)}


def _tracks(n: int) -> np.ndarray:
    return np.arange(n)


def build_graph(sq, pairs) -> fhgraph.ViewGraph:
    """A ViewGraph of the given (i, j) pairs of a sequence; every point is its own track."""
    g = fhgraph.ViewGraph(sigma=SIGMA)
    for i, j in pairs:
        g.add_pair(i, j, sq.x[i], sq.x[j], sq.labels, tracks=_tracks(len(sq.labels)))
    return g


def all_pairs(V: int) -> list:
    return [(i, j) for i in range(V) for j in range(i + 1, V)]


def chain_pairs(V: int, neighbours: int = 3) -> list:
    return [(v, v + d) for v in range(V) for d in range(1, neighbours + 1) if v + d < V]


def _transfer(H: np.ndarray, x: np.ndarray) -> np.ndarray:
    y = np.column_stack([x, np.ones(len(x))]) @ H.T
    return y[:, :2] / y[:, 2:3]


# -- 1. calibration Monte Carlo -----------------------------------------------------------------
def calibration_scene(seed: int):
    return simulate_sequence(4, 2, points_per_plane=30, off_plane_points=30, step_degrees=15, sigma=0.0, rng=seed)


def bench_calibration(cfg: Config, seed: int) -> dict:
    """Empirical vs predicted transfer covariance of the three variants over ``cfg.draws`` draws."""
    sq0 = calibration_scene(seed)
    V = len(sq0.P)
    pairs = all_pairs(V)
    planes = sorted(int(k) for k in np.unique(sq0.labels[sq0.labels >= 0]))
    probes = [(p, k) for p in cfg.probe_pairs for k in planes]
    xs = {(p, k): sq0.x_true[p[0]][sq0.labels == k][:cfg.probe_points] for p, k in probes}
    ys = {(p, k): sq0.x_true[p[1]][sq0.labels == k][:cfg.probe_points] for p, k in probes}
    variants = calibration_variants(cfg.link_sigma_sweep)
    rec = {v: {"e": {pk: [] for pk in probes}, "C": {pk: [] for pk in probes}, "H_err": [], "F_err": [],
               "iterations": [], "status": [], "time_s": [], "links": None} for v in variants}
    failures = {v: [] for v in variants}
    for d in range(cfg.draws):
        sq = sq0.with_noise(SIGMA, np.random.default_rng([seed, 1, d]))
        for name, kw in variants.items():
            r = rec[name]
            try:
                t0 = time.perf_counter()
                res = build_graph(sq, pairs).optimize(**kw)
                r["time_s"].append(time.perf_counter() - t0)
            except (ValueError, RuntimeError) as exc:  # a draw the estimator cannot handle: counted
                failures[name].append(f"draw {d}: {exc}")
                continue
            r["links"] = res.links
            r["iterations"].append(res.iterations)
            r["status"].append(str(res.status))
            for (i, j), pr in res.pairs.items():
                r["F_err"].append(epipolar_error(pr.F, sq0.x_true[i], sq0.x_true[j]))
                for k in pr.H:
                    m = sq0.labels == k
                    r["H_err"].append(transfer_error(pr.H[k], sq0.x_true[i][m], sq0.x_true[j][m]))
            for pk in probes:
                (p, k) = pk
                pr = res.pairs[p]
                r["e"][pk].append(_transfer(pr.H[k], xs[pk]) - ys[pk])
                r["C"][pk].append(pr.covariance_transfer(k, xs[pk]))
    out = {"scene": {"views": V, "pairs": len(pairs), "planes": planes, "points": int(len(sq0.labels)),
                     "points_per_plane": 30, "off_plane_points": 30, "step_degrees": 15, "seed": seed},
           "draws": cfg.draws, "probe_pairs": [list(p) for p in cfg.probe_pairs], "probe_points": cfg.probe_points,
           "nees_band_95": [2 - 1.96 * 2 / np.sqrt(cfg.draws), 2 + 1.96 * 2 / np.sqrt(cfg.draws)], "variants": {}}
    for name, r in rec.items():
        per_probe, ratios, ratios_s, nees_all = [], [], [], []
        for pk in probes:
            e = np.array(r["e"][pk])  # (D, M, 2)
            C = np.array(r["C"][pk])  # (D, M, 2, 2)
            if len(e) < 2:
                continue
            mse = np.einsum("dma,dmb->mab", e, e) / len(e)
            dev = e - e.mean(axis=0)
            samp = np.einsum("dma,dmb->mab", dev, dev) / (len(e) - 1)
            Cbar = C.mean(axis=0)
            tr_pred = np.trace(Cbar, axis1=1, axis2=2)
            ratio = np.trace(mse, axis1=1, axis2=2) / tr_pred
            ratio_s = np.trace(samp, axis1=1, axis2=2) / tr_pred
            nees = np.einsum("dma,dmab,dmb->dm", e, np.linalg.inv(C), e)  # (D, M)
            ratios += ratio.tolist()
            ratios_s += ratio_s.tolist()
            nees_all.append(nees.mean(axis=0))
            (p, k) = pk
            per_probe.append({"pair": list(p), "plane": k, "trace_ratio": float(ratio.mean()),
                              "trace_ratio_sample": float(ratio_s.mean()), "nees": float(nees.mean()),
                              "pred_trace_px2": float(tr_pred.mean()),
                              "emp_trace_px2": float(np.trace(mse, axis1=1, axis2=2).mean()),
                              "bias_px": float(np.linalg.norm(e.mean(axis=0), axis=1).mean())})
        nees_all = np.concatenate(nees_all) if nees_all else np.array([np.nan])
        its = np.array(r["iterations"], float)
        out["variants"][name] = {
            "options": {k: list(v) if isinstance(v, tuple) else v for k, v in variants[name].items()},
            "links": r["links"], "draws_ok": len(r["iterations"]), "failures": failures[name][:5],
            "n_failures": len(failures[name]),
            "not_converged": int(sum(s != "converged" for s in r["status"])),
            "iterations_mean": float(its.mean()) if its.size else None,
            "time_s": _stats(r["time_s"]) if r["time_s"] else None,
            "H_err_px_mean": float(np.mean(r["H_err"])) if r["H_err"] else None,
            "F_err_px_mean": float(np.mean(r["F_err"])) if r["F_err"] else None,
            "trace_ratio_mean": float(np.mean(ratios)) if ratios else None,
            "trace_ratio_median": float(np.median(ratios)) if ratios else None,
            "trace_ratio_sample_mean": float(np.mean(ratios_s)) if ratios_s else None,
            "nees_mean": float(np.mean(nees_all)),
            "nees_min_point": float(np.min(nees_all)), "nees_max_point": float(np.max(nees_all)),
            "per_probe": per_probe,
        }
    out["verdict"] = calibration_verdict(out)
    return out


HONEST = (0.8, 1.25)  # trace ratio (and NEES / 2) counted as honest


def calibration_verdict(cal: dict) -> dict:
    """Which linked weighting is closer to honest, how overconfident "none" is, and the accuracy gain
    of linking (empirical MSE, linked / unlinked) against the gain the predicted covariances claim."""
    v = cal["variants"]
    closer = min(("linked_none", "linked_split", "linked_track"), key=lambda n: abs(np.log(v[n]["trace_ratio_mean"])))

    def honest(n):
        return bool(HONEST[0] <= v[n]["trace_ratio_mean"] <= HONEST[1]
                    and HONEST[0] <= v[n]["nees_mean"] / 2 <= HONEST[1])

    def gains(n):  # mean over probes of linked / unlinked, empirical and predicted
        a, b = v[n]["per_probe"], v["unlinked"]["per_probe"]
        return (float(np.mean([x["emp_trace_px2"] / y["emp_trace_px2"] for x, y in zip(a, b)])),
                float(np.mean([x["pred_trace_px2"] / y["pred_trace_px2"] for x, y in zip(a, b)])))

    return {"closer_linked_weighting": closer.split("_")[1],
            "honest": {n: honest(n) for n in v},
            "none_overconfidence_trace": v["linked_none"]["trace_ratio_mean"],
            "none_overconfidence_nees": v["linked_none"]["nees_mean"] / 2.0,
            "split_trace_ratio": v["linked_split"]["trace_ratio_mean"],
            "split_nees": v["linked_split"]["nees_mean"],
            "track_trace_ratio": v["linked_track"]["trace_ratio_mean"],
            "track_nees": v["linked_track"]["nees_mean"],
            "mse_linked_over_unlinked": {n: gains(n)[0] for n in v if n != "unlinked"},
            "pred_linked_over_unlinked": {n: gains(n)[1] for n in v if n != "unlinked"}}


# -- 2. time and memory (worker runs in a subprocess) --------------------------------------------
def _status_kib(key: str) -> int:
    with open("/proc/self/status") as f:
        return int(re.search(rf"^{key}:\s+(\d+)", f.read(), re.M).group(1))


def _reset_hwm() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def sequence(kind: str, V: int, cfg_chain_total: int, seed: int):
    """(scene, pairs) of one scaling configuration; see the module docstring."""
    if kind == "all_pairs":
        return simulate_sequence(V, 2, step_degrees=5.0, sigma=SIGMA, rng=np.random.default_rng([seed, 2, V])), \
            all_pairs(V)
    if kind == "chain3":
        sq = simulate_sequence(cfg_chain_total, 2, step_degrees=1.5, sigma=SIGMA, rng=np.random.default_rng([seed, 3]))
        return sq, chain_pairs(V)
    raise ValueError(f"kind: expected 'all_pairs' or 'chain3', got {kind!r}")


def _run_mode(mode: str, sq, pairs):
    if mode == "per_pair":
        return [fhgraph.estimate(sq.x[i], sq.x[j], sq.labels, sigma=SIGMA) for i, j in pairs]
    g = build_graph(sq, pairs)
    if mode == "unlinked":
        return g.optimize(links=())
    return g.optimize(links=("homography",))


def _useful_iterations(history: list) -> int:
    h = np.asarray(history, float)
    ok = np.nonzero(h - h[-1] <= CONVERGED_REL * abs(h[-1]))[0]
    return int(ok[0])


def scaling_worker(kind: str, V: int, mode: str, chain_total: int, reps: int, budget_s: float, traced: bool,
                   seed: int) -> dict:
    """One (sequence, V, mode): peak memory of the first call, median time of up to ``reps`` calls."""
    sq, pairs = sequence(kind, V, chain_total, seed)
    warm = simulate_sequence(3, 2, step_degrees=5.0, sigma=SIGMA, rng=seed)
    _run_mode(mode, warm, all_pairs(3))  # first-call costs (imports, GTSAM set-up)
    rss0 = _status_kib("VmRSS")
    hwm_ok = _reset_hwm()
    st0 = _steal_ticks()
    t0, c0 = time.perf_counter(), time.process_time()
    out = _run_mode(mode, sq, pairs)
    times, cpu = [time.perf_counter() - t0], [time.process_time() - c0]
    hwm = _status_kib("VmHWM")
    while len(times) < reps and sum(times) < budget_s:
        t0, c0 = time.perf_counter(), time.process_time()
        _run_mode(mode, sq, pairs)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    steal = _steal_fraction(st0, _steal_ticks())
    traced_peak = None
    if traced:
        tracemalloc.start()
        _run_mode(mode, sq, pairs)
        traced_peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
    row = {"kind": kind, "views": V, "pairs": len(pairs), "mode": mode, "time_s": _stats(times), "cpu_s": _stats(cpu),
           "times_raw": times, "cpu_raw": cpu, "steal_fraction": steal,
           "peak_rss_delta_mib": (hwm - rss0) / 1024 if hwm_ok else None, "rss_before_mib": rss0 / 1024,
           "tracemalloc_peak_mib": traced_peak}
    if mode == "per_pair":
        results = dict(zip(pairs, out))
        row["iterations"] = int(sum(r.iterations for r in out))
        row["status"] = "converged" if all(str(r.status) == "converged" for r in out) else "not all converged"
    else:
        results = out.pairs
        row["iterations"] = out.iterations
        row["useful_iterations"] = _useful_iterations(out.cost_history)
        row["status"] = str(out.status)
        row["links"] = out.links
        row["final_cost_px2"] = out.final_cost
        row["link_cost_px2"] = out.link_cost
        if mode == "linked":
            t0 = time.perf_counter()
            pr = out.pairs[pairs[0]]
            k = sorted(pr.H)[0]
            pr.covariance_transfer(k, sq.x_true[pairs[0][0]][sq.labels == k][:5])
            row["covariance_query_s"] = time.perf_counter() - t0
            row["lm_step_s"] = lm_step_times(pr)
    row["H_err_px_mean"] = float(np.mean([transfer_error(r.H[k], sq.x_true[i][sq.labels == k],
                                                         sq.x_true[j][sq.labels == k])
                                          for (i, j), r in results.items() for k in r.H]))
    row["F_err_px_mean"] = float(np.mean([epipolar_error(r.F, sq.x_true[i], sq.x_true[j])
                                          for (i, j), r in results.items()]))
    return row


def _best(f, reps: int = 5) -> float:
    """Minimum CPU time (``time.process_time``, s) of ``reps`` calls of f."""
    best = np.inf
    for _ in range(reps):
        c0 = time.process_time()
        f()
        best = min(best, time.process_time() - c0)
    return float(best)


def _steal_ticks() -> tuple:
    """(steal, total) CPU ticks of the machine from /proc/stat ((0, 0) where unavailable)."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return 0, 0
    return (v[7] if len(v) > 7 else 0), sum(v)


def _steal_fraction(t0: tuple, t1: tuple) -> float | None:
    """Share of the machine's CPU time stolen by the hypervisor between two ``_steal_ticks``."""
    return (t1[0] - t0[0]) / (t1[1] - t0[1]) if t1[1] > t0[1] else None


def lm_step_times(pair_result) -> dict:
    """The parts of one LM iteration of the linked graph at its solution, best of 5 (CPU seconds).

    Uses the graph the solve ran on (internal: ``TwoViewResult._state.linked``, the
    ``LinkedGraph``): linearize = ``graph.linearize`` (all factor callbacks with Jacobians),
    solve = ``GaussianFactorGraph.optimize`` (COLAMD + multifrontal elimination), error =
    ``graph.error`` (callbacks without Jacobians; LM evaluates it for each trial step)."""
    lg = pair_result._state.linked
    graph, values = lg.graph(), lg.values()
    lin = graph.linearize(values)
    return {"linearize": _best(lambda: graph.linearize(values)), "solve": _best(lin.optimize),
            "error": _best(lambda: graph.error(values))}


def _fit(rows: list, key: str = "time_s") -> dict:
    """Slope of log(min key) vs log(pairs) and a straight-line fit; key "time_s" (wall) or "cpu_s".

    The minimum over the repetitions is the time least disturbed by other load on the machine."""
    rows = [r for r in rows if key in r]
    n = np.array([r["pairs"] for r in rows], float)
    t = np.array([r[key]["min"] for r in rows])
    if len(n) < 2:
        return {}
    b, a = np.polyfit(n, t, 1)
    return {"slope_log_time_vs_log_pairs": float(np.polyfit(np.log(n), np.log(t), 1)[0]),
            "ms_per_pair_linear_fit": float(1e3 * b), "intercept_s": float(a)}


def linked_iteration_cost(rows: list) -> list:
    """Per (sequence, V): CPU ms per LM iteration per pair of the linked solve, estimated as
    (linked - per_pair) CPU time (minima) / (LM iterations x pairs) (optimize runs the per-pair
    estimates first)."""
    out = []
    for r in rows:
        if r["mode"] != "linked" or "cpu_s" not in r:
            continue
        base = [q for q in rows if q["mode"] == "per_pair" and q["kind"] == r["kind"] and q["views"] == r["views"]]
        if not base or "cpu_s" not in base[0]:
            continue
        extra = r["cpu_s"]["min"] - base[0]["cpu_s"]["min"]
        out.append({"kind": r["kind"], "views": r["views"], "pairs": r["pairs"], "links": r["links"]["homography"],
                    "iterations": r["iterations"], "linked_extra_cpu_s": extra,
                    "ms_per_iteration_per_pair": 1e3 * extra / max(r["iterations"], 1) / r["pairs"]})
    return out


def _merge_rounds(first: dict, later: list) -> dict:
    """One row from the rounds of a (sequence, V, mode): memory from the first round, all timings
    pooled, the LM-step parts and the covariance query at their minimum."""
    row = dict(first)
    rounds = [first] + later
    row["time_s"] = _stats([t for r in rounds for t in r["times_raw"]])
    row["cpu_s"] = _stats([t for r in rounds for t in r["cpu_raw"]])
    row["rounds"] = len(rounds)
    row["steal_fraction"] = [r.get("steal_fraction") for r in rounds]
    if "lm_step_s" in first:
        row["lm_step_s"] = {k: min(r["lm_step_s"][k] for r in rounds) for k in first["lm_step_s"]}
        row["covariance_query_s"] = min(r["covariance_query_s"] for r in rounds)
    return row


def bench_scaling(cfg: Config, seed: int) -> dict:
    """Every (sequence, V, mode), each in a subprocess unless ``cfg.subprocess`` is False.

    ``cfg.rounds`` rounds over all configurations (so that a burst of other load on the machine
    hits a few timings of many configurations rather than all of one); memory and tracemalloc in
    the first round only."""
    jobs = [(kind, V, mode) for kind, views in (("all_pairs", cfg.all_pairs_views), ("chain3", cfg.chain_views))
            for V in views for mode in MODES]
    first, later = {}, {job: [] for job in jobs}
    for rnd in range(cfg.rounds):
        for kind, V, mode in jobs:
            traced = cfg.tracemalloc and rnd == 0
            if cfg.subprocess:
                cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", kind, str(V), mode,
                       "--chain-total", str(cfg.chain_total), "--reps", str(cfg.reps), "--budget", str(cfg.budget_s),
                       "--seed", str(seed)] + ([] if traced else ["--no-tracemalloc"])
                env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
                proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
                if proc.returncode != 0:
                    raise RuntimeError(f"worker {kind} V={V} {mode} failed:\n{proc.stderr[-3000:]}")
                row = json.loads(proc.stdout.strip().splitlines()[-1])
            else:
                row = scaling_worker(kind, V, mode, cfg.chain_total, cfg.reps, cfg.budget_s, traced, seed)
            if rnd == 0:
                first[kind, V, mode] = row
            else:
                later[kind, V, mode].append(row)
            pr = row["peak_rss_delta_mib"]
            print(f"  round {rnd}: {kind} V={V} ({row['pairs']} pairs) {mode}: {row['time_s']['min']:.3f} s "
                  f"(CPU {row['cpu_s']['min']:.3f} s), peak RSS +{'n/a' if pr is None else f'{pr:.1f}'} MiB, "
                  f"iterations {row['iterations']}, load {os.getloadavg()[0]:.2f}", flush=True)
    rows = [_merge_rounds(first[job], later[job]) for job in jobs]
    return {"rows": rows, **scaling_fits(rows)}


def scaling_fits(rows: list) -> dict:
    sel = {(kind, mode): [r for r in rows if r["kind"] == kind and r["mode"] == mode]
           for kind in ("all_pairs", "chain3") for mode in MODES}
    return {"fits": {kind: {mode: _fit(sel[kind, mode]) for mode in MODES} for kind in ("all_pairs", "chain3")},
            "fits_cpu": {kind: {mode: _fit(sel[kind, mode], "cpu_s") for mode in MODES}
                         for kind in ("all_pairs", "chain3")},
            "linked_iteration_cost": linked_iteration_cost(rows), "lm_step_fits": lm_step_fits(rows)}


def lm_step_fits(rows: list) -> dict:
    """Per sequence: log-log slope vs pairs of each part of one linked LM iteration."""
    out = {}
    for kind in ("all_pairs", "chain3"):
        sel = [r for r in rows if r["kind"] == kind and r["mode"] == "linked" and "lm_step_s" in r]
        if len(sel) >= 2:
            n = np.log([r["pairs"] for r in sel])
            out[kind] = {part: float(np.polyfit(n, np.log([r["lm_step_s"][part] for r in sel]), 1)[0])
                         for part in ("linearize", "solve", "error")}
    return out


def plot_scaling(scaling: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    styles = {"linked": "o-", "unlinked": "s--", "per_pair": "^:"}
    colors = {"all_pairs": "tab:blue", "chain3": "tab:red"}
    names = {"all_pairs": "all pairs of V = 3..11 views", "chain3": "chain, 3 neighbours"}
    for kind in ("all_pairs", "chain3"):
        for mode in MODES:
            rows = [r for r in scaling["rows"] if r["kind"] == kind and r["mode"] == mode]
            if not rows:
                continue
            n = np.array([r["pairs"] for r in rows], float)
            t = np.array([r.get("cpu_s", r["time_s"])["min"] for r in rows])
            fit = scaling.get("fits_cpu", scaling["fits"])[kind][mode]
            lab = f"{names[kind]}, {mode}" + (f" (slope {fit['slope_log_time_vs_log_pairs']:.2f})" if fit else "")
            axes[0].loglog(n, t, styles[mode], color=colors[kind], label=lab)
            axes[1].plot(n, 1e3 * t / n, styles[mode], color=colors[kind], label=f"{names[kind]}, {mode}")
            mem = [r["peak_rss_delta_mib"] for r in rows]
            if all(m is not None for m in mem):
                axes[2].plot(n, mem, styles[mode], color=colors[kind], label=f"{names[kind]}, {mode}: peak RSS")
            tm = [(r["pairs"], r["tracemalloc_peak_mib"]) for r in rows if r["tracemalloc_peak_mib"] is not None]
            if tm and mode == "linked":
                axes[2].plot(*zip(*tm), "x-.", color=colors[kind], alpha=0.6,
                             label=f"{names[kind]}, linked: tracemalloc")
    rows = [r for r in scaling["rows"] if r["mode"] == "per_pair"]
    if rows:
        n = np.array(sorted({r["pairs"] for r in rows}), float)
        ref = np.median([r.get("cpu_s", r["time_s"])["min"] / r["pairs"] for r in rows])
        axes[0].loglog(n, ref * n, color="gray", lw=0.8, label="slope 1 (linear)")
    axes[0].set_ylabel("CPU time [s] (minimum over the runs)")
    axes[1].set_ylabel("CPU time per pair [ms]")
    axes[2].set_ylabel("peak memory increase [MiB]")
    for a in axes:
        a.set_xlabel("number of pairs")
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=6.5)
    fig.suptitle("fhgraph.ViewGraph: linked (homography composition) vs unlinked graph vs per-pair estimate")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# -- 2b. overhead of GTSAM's nonlinear optimizers with Python factors ---------------------------
def _trivial_error(k, seen, this, values, H):
    seen.append(values is seen[0])  # seen[0]: the caller's Values object
    if H is not None:
        H[0] = np.eye(3)
    return values.atVector(k) - 1.0


def _gn_seconds(graph, values, iterations: int) -> float:
    """CPU s of ``gtsam.GaussNewtonOptimizer`` run for exactly ``iterations`` iterations."""
    p = gtsam.GaussNewtonParams()
    p.setMaxIterations(iterations)
    p.setRelativeErrorTol(0.0)
    p.setAbsoluteErrorTol(0.0)
    p.setErrorTol(0.0)
    c0 = time.process_time()
    gtsam.GaussNewtonOptimizer(graph, values, p).optimize()
    return time.process_time() - c0


def _gn_python_step(graph, values):
    """One Gauss-Newton step driven from Python: linearize, solve, retract, error."""
    delta = graph.linearize(values).optimize()
    new = values.retract(delta)
    graph.error(new)
    return new


def bench_gtsam_overhead(cfg: Config, seed: int) -> dict:
    """Cost of one Gauss-Newton iteration run by GTSAM's optimizer vs the same step driven from Python.

    (a) M trivial ``gtsam.CustomFactor`` s (one 3-vector each): ``graph.linearize`` vs one
    ``GaussNewtonOptimizer`` iteration, and how many callbacks receive the caller's own ``Values``
    object (all of them in ``graph.linearize(values)``; none inside the optimizer, whose callbacks
    each get a fresh Python copy of all M variables). (b) The linked chain3 graphs at their solution: GTSAM's GN iteration,
    ((3 iterations) - (1 iteration)) / 2, vs ``_gn_python_step``; best of 2 / 3, CPU seconds.
    """
    out = {"trivial": [], "linked": []}
    noise = gtsam.noiseModel.Isotropic.Sigma(3, 1.0)
    for M in cfg.overhead_factors:
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        seen = [values]
        for k in range(M):
            values.insert(k, np.zeros(3))
            graph.add(gtsam.CustomFactor(noise, [k], partial(_trivial_error, k, seen)))
        t_lin = _best(lambda: graph.linearize(values), 3)
        del seen[1:]
        graph.linearize(values)
        own_lin, n_lin = sum(seen[1:]), len(seen) - 1
        del seen[1:]
        t_gn = min(_gn_seconds(graph, values, 1) for _ in range(2))
        own_gn, n_gn = sum(seen[1:]), len(seen) - 1
        del seen[1:]
        out["trivial"].append({"factors": M, "linearize_s": t_lin, "gn_iteration_s": t_gn,
                               "callbacks_in_linearize": n_lin, "own_values_in_linearize": int(own_lin),
                               "callbacks_in_gn": n_gn, "own_values_in_gn": int(own_gn)})
        print(f"  {M} trivial factors: linearize {1e3 * t_lin:.1f} ms, GTSAM GN iteration {1e3 * t_gn:.1f} ms",
              flush=True)
    for V in cfg.overhead_chain_views:
        sq, pairs = sequence("chain3", V, cfg.chain_total, seed)
        res = build_graph(sq, pairs).optimize(links=("homography",))
        lg = res.pairs[pairs[0]]._state.linked  # internal: the LinkedGraph the solve ran on
        graph, values = lg.graph(), lg.values()
        t1 = min(_gn_seconds(graph, values, 1) for _ in range(2))
        t3 = min(_gn_seconds(graph, values, 3) for _ in range(2))
        t_py = _best(lambda: _gn_python_step(graph, values), 3)
        out["linked"].append({"views": V, "pairs": len(pairs), "variables": int(values.size()),
                              "factors": int(graph.size()), "gtsam_gn_iteration_s": (t3 - t1) / 2,
                              "python_gn_step_s": t_py})
        print(f"  chain3 V={V}: GTSAM GN iteration {1e3 * (t3 - t1) / 2:.0f} ms, Python-driven step "
              f"{1e3 * t_py:.0f} ms", flush=True)
    for key, x, y in (("trivial", "factors", "gn_iteration_s"), ("linked", "pairs", "gtsam_gn_iteration_s")):
        rows = out[key]
        if len(rows) >= 2:
            out[f"slope_{key}"] = float(np.polyfit(np.log([r[x] for r in rows]), np.log([r[y] for r in rows]), 1)[0])
    if len(out["linked"]) >= 2:
        rows = out["linked"]
        out["slope_linked_python"] = float(np.polyfit(np.log([r["pairs"] for r in rows]),
                                                      np.log([r["python_gn_step_s"] for r in rows]), 1)[0])
    return out


# -- 3. estimate_many ---------------------------------------------------------------------------
def many_jobs(n: int, seed: int) -> list:
    """n (x1, x2, labels) jobs; a scene the joint estimate rejects as degenerate is redrawn."""
    jobs = []
    for t in range(n):
        for attempt in range(100):
            sc = simulate(1 + t % 3, sigma=SIGMA, rng=np.random.default_rng([seed, 4, t, attempt]))
            try:
                fhgraph.estimate(sc.x1, sc.x2, sc.labels, options={"max_iterations": 1})
            except ValueError:
                continue
            break
        jobs.append((sc.x1, sc.x2, sc.labels))
    return jobs


def _max_diff(a: list, b: list) -> dict:
    dF = max(float(np.abs(x.F - y.F).max()) for x, y in zip(a, b))
    dH = max(max(float(np.abs(x.H[k] - y.H[k]).max()) for k in x.H) if x.H else 0.0 for x, y in zip(a, b))
    de = max(float(np.abs(x.e2 - y.e2).max()) for x, y in zip(a, b))
    dc = max(abs(x.final_cost - y.final_cost) / max(abs(x.final_cost), 1e-300) for x, y in zip(a, b))
    di = sum(x.iterations != y.iterations for x, y in zip(a, b))
    return {"F": dF, "H": dH, "e2": de, "final_cost_rel": dc, "iterations_differ": int(di)}


def _run_many(jobs: list, workers: int | None):
    """(results, wall s, CPU s of this process and of the pool's worker processes, steal fraction)."""
    st0 = _steal_ticks()
    t0, c0 = time.perf_counter(), time.process_time()
    ch0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if workers is None:
        results = fhgraph.estimate_many(jobs, progress=False)
    else:
        with cf.ProcessPoolExecutor(max_workers=workers) as ex:  # start-up and shut-down timed
            results = fhgraph.estimate_many(jobs, executor=ex, progress=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    ch1 = resource.getrusage(resource.RUSAGE_CHILDREN)  # the workers have been joined: their CPU time counts
    cpu += (ch1.ru_utime + ch1.ru_stime) - (ch0.ru_utime + ch0.ru_stime)
    return results, wall, cpu, _steal_fraction(st0, _steal_ticks())


def bench_many(cfg: Config, seed: int) -> dict:
    """estimate_many serially and on process pools, ``cfg.many_reps`` rounds in rotating order."""
    jobs = many_jobs(cfg.many, seed)
    executors = [None] + list(cfg.pool_sizes)
    name = {w: "None (serial)" if w is None else f"ProcessPoolExecutor({w})" for w in executors}
    walls, cpus, steals = ({w: [] for w in executors} for _ in range(3))
    results = {}
    for rep in range(cfg.many_reps):
        order = executors[rep % len(executors):] + executors[:rep % len(executors)]
        for w in order:
            res, wall, cpu, steal = _run_many(jobs, w)
            walls[w].append(wall)
            cpus[w].append(cpu)
            steals[w].append(steal)
            results.setdefault(w, res)
    rows = []
    for w in executors:
        row = {"executor": name[w], "wall_s": float(np.median(walls[w])), "wall_s_all": walls[w],
               "cpu_s": float(np.median(cpus[w])), "steal_fraction": steals[w]}
        if w is not None:
            diff = _max_diff(results[None], results[w])
            row["max_diff"] = diff
            row["agree_1e-12"] = bool(max(diff["F"], diff["H"], diff["e2"], diff["final_cost_rel"]) <= 1e-12
                                      and diff["iterations_differ"] == 0)
        rows.append(row)
    for r in rows:
        r["ms_per_pair"] = 1e3 * r["wall_s"] / len(jobs)
        r["speedup_vs_serial"] = rows[0]["wall_s"] / r["wall_s"]
    return {"pairs": len(jobs), "planes": "1 + t % 3", "reps": cfg.many_reps, "rows": rows,
            "all_agree": all(r.get("agree_1e-12", True) for r in rows),
            "start_method": __import__("multiprocessing").get_start_method()}


# -- profile ------------------------------------------------------------------------------------
PHASES = [  # (label, function name, file fragment); "~" = a C++ builtin
    ("ViewGraph.optimize (total)", "optimize", "viewgraph.py"),
    ("  fhgraph.estimate per pair (initial values)", "estimate", "_estimate.py"),
    ("  ViewGraph._add_links (triplet enumeration, over all view triples)", "_add_links", "viewgraph.py"),
    ("  LinkedGraph.graph (factor building)", "graph", "viewgraph.py"),
    ("  solve (all LM runs: per-pair ones and the linked one)", "solve", "_solve.py"),
    ("    of which the linked LM (solve called by ViewGraph.optimize)", "solve", "_solve.py<viewgraph.py"),
    ("    gtsam LevenbergMarquardtOptimizer.optimize (incl. callbacks)", "optimize", "~"),
    ("    _composition_error callbacks (links)", "_composition_error", "factors.py"),
    ("    _homography_error callbacks (plane data)", "_homography_error", "factors.py"),
    ("    _epipolar_error callbacks (off-plane data)", "_epipolar_error", "factors.py"),
    ("    _linear_error callbacks (gauge)", "_linear_error", "factors.py"),
    ("  graph.error evaluations (cost history, link cost)", "error", "~"),
    ("  ViewGraph._pair_result (per-pair results)", "_pair_result", "viewgraph.py"),
]


def profile_linked(cfg: Config, seed: int) -> dict:
    """cProfile of one linked optimize of the longest chain3 sequence."""
    import cProfile
    import pstats

    V = max(cfg.chain_views)
    sq, pairs = sequence("chain3", V, cfg.chain_total, seed)
    warm = simulate_sequence(3, 2, step_degrees=5.0, sigma=SIGMA, rng=seed)
    build_graph(warm, all_pairs(3)).optimize(links=("homography",))
    g = build_graph(sq, pairs)
    prof = cProfile.Profile()
    prof.enable()
    res = g.optimize(links=("homography",))
    prof.disable()
    st = pstats.Stats(prof)
    phases, total = [], None
    for label, name, frag in PHASES:
        if frag == "~":
            hits = [v for (fn, _, fname), v in st.stats.items() if fn == "~" and fname.endswith(f".{name}>")]
        elif "<" in frag:  # only the calls from one caller file: (cc, nc, tt, ct) of that caller
            frag, caller = frag.split("<")
            hits = [(c[0], c[1], c[2], c[3]) for (fn, _, fname), v in st.stats.items()
                    if fname == name and fn.endswith(frag) for (cfn, _, _), c in v[4].items() if cfn.endswith(caller)]
        else:
            hits = [v for (fn, _, fname), v in st.stats.items() if fname == name and fn.endswith(frag)]
        if not hits:
            continue
        calls, own, cum = sum(h[1] for h in hits), sum(h[2] for h in hits), sum(h[3] for h in hits)
        total = total or cum
        phases.append({"phase": label, "calls": int(calls), "cum_s": cum, "own_s": own, "percent": 100 * cum / total})
    return {"what": f"chain3, {V} views, {len(pairs)} pairs, {res.links['homography']} links, "
                    f"{res.iterations} LM iterations", "total_s": total, "phases": phases}


# -- output -------------------------------------------------------------------------------------
def _version(dist: str) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(dist)
    except PackageNotFoundError:
        return "?"


def meta(mode: str) -> dict:
    cpu = "?"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = re.search(r"model name\s*:\s*(.*)", f.read()).group(1)
    except (OSError, AttributeError):
        pass
    return {"date": time.strftime("%Y-%m-%d %H:%M:%S"), "run": mode, "python": platform.python_version(),
            "platform": platform.platform(), "cpu": cpu, "cpus": os.cpu_count(), "loadavg_at_start": os.getloadavg(),
            "numpy": np.__version__, "gtsam": _version("gtsam"), "fhgraph": fhgraph.__version__,
            "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS")}


def _f(x, fmt=".3f") -> str:
    return "-" if x is None else format(x, fmt)


def markdown(res: dict) -> str:
    m = res["meta"]
    L = ["# fhgraph.ViewGraph benchmark", "",
         f"{m['date']} ({m['run']} run), {m['cpu']} ({m['cpus']} CPUs, load average at start "
         f"{', '.join(f'{x:.2f}' for x in m['loadavg_at_start'])}), Python {m['python']}, numpy {m['numpy']}, "
         f"gtsam {m['gtsam']}, fhgraph {m['fhgraph']}, OPENBLAS_NUM_THREADS={m['OPENBLAS_NUM_THREADS']}. "
         "The machine is shared with other work: single timings are noisy. Produced by "
         "`benchmarks/bench_viewgraph.py` (its docstring describes every measurement)."
         + "".join(f" Part {k} re-measured {v['date']} (load average {v['loadavg_at_start'][0]:.2f})."
                   for k, v in m.get("remeasured", {}).items()), ""]
    c = res.get("calibration")
    if c:
        s = c["scene"]
        lo, hi = c["nees_band_95"]
        L += [f"## 1. Covariance calibration ({c['draws']} noise draws, sigma 1 px)", "",
              f"Scene: `simulate_sequence(4, 2, points_per_plane=30, off_plane_points=30, step_degrees=15, sigma=0, "
              f"rng={s['seed']})`, {s['points']} points seen in all {s['views']} views, all {s['pairs']} pairs in one "
              f"graph. Probes: pairs {', '.join(str(tuple(p)) for p in c['probe_pairs'])} x planes {s['planes']}, "
              f"{c['probe_points']} noise-free points each. trace ratio = trace E[e e^T] / trace mean(predicted "
              "covariance_transfer), e = H_k x - x_true (1 = honest, > 1 = overconfident); NEES = mean e^T C^-1 e "
              f"(2 = honest; 95 % band of one point {lo:.2f}-{hi:.2f}).", "",
              "| variant | link_sigma px | links | trace ratio (mean) | trace ratio (median) | "
              "trace ratio, sample cov | NEES (mean) | "
              "NEES range over points | eq. 17 H err px | eq. 18 F err px | LM iterations | time per draw s | "
              "failed / not converged |",
              "|:---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for name, v in c["variants"].items():
            links = v["links"]["homography"] if v["links"] else 0
            ls = v["options"].get("link_sigma", 1.0) if v["options"].get("links") else None
            L.append(f"| {name} | {_f(ls, 'g')} | {links} | {_f(v['trace_ratio_mean'])} | "
                     f"{_f(v['trace_ratio_median'])} | "
                     f"{_f(v['trace_ratio_sample_mean'])} | {_f(v['nees_mean'])} | {_f(v['nees_min_point'], '.2f')}-"
                     f"{_f(v['nees_max_point'], '.2f')} | {_f(v['H_err_px_mean'], '.4f')} | "
                     f"{_f(v['F_err_px_mean'], '.4f')} | {_f(v['iterations_mean'], '.2f')} | "
                     f"{_f(v['time_s']['median'] if v['time_s'] else None)} | "
                     f"{v['n_failures']} / {v['not_converged']} |")
        L += ["", "Per probe (trace ratio / NEES / predicted trace px^2 / empirical MSE trace px^2):", "",
              "| pair | plane | " + " | ".join(VARIANTS) + " |", "|:---|---:|" + "---:|" * len(VARIANTS)]
        first = next(iter(c["variants"].values()))["per_probe"]
        for n, pp in enumerate(first):
            cells = []
            for name in VARIANTS:
                q = c["variants"][name]["per_probe"][n]
                cells.append(f"{q['trace_ratio']:.2f} / {q['nees']:.2f} / {q['pred_trace_px2']:.3f} / "
                             f"{q['emp_trace_px2']:.3f}")
            L.append(f"| {tuple(pp['pair'])} | {pp['plane']} | " + " | ".join(cells) + " |")
        vd = calibration_verdict(c)
        hon = [n for n, h in vd["honest"].items() if h]
        L += ["", "Linked / unlinked, mean over the probes: empirical MSE (the real accuracy gain) and predicted "
                  "variance (the gain the covariances claim):", "", "| variant | empirical MSE ratio | predicted "
                  "variance ratio |", "|:---|---:|---:|"]
        for n in vd["mse_linked_over_unlinked"]:
            L.append(f"| {n} | {vd['mse_linked_over_unlinked'][n]:.3f} | {vd['pred_linked_over_unlinked'][n]:.3f} |")
        L += ["", f"**Verdict:** honest (trace ratio and NEES / 2 within {HONEST[0]}-{HONEST[1]}): "
                  f"{', '.join(hon) if hon else 'none of the variants'}. Of the three linked weightings, "
                  f"\"{vd['closer_linked_weighting']}\" is the closest to honest: weighting=\"none\" is "
                  f"overconfident by a factor {vd['none_overconfidence_trace']:.2f} in the transfer variance "
                  f"(NEES / 2 = {vd['none_overconfidence_nees']:.2f}), \"split\" has trace ratio "
                  f"{vd['split_trace_ratio']:.2f} and NEES {vd['split_nees']:.2f} (< 1 / < 2: underconfident), "
                  f"\"track\" {vd['track_trace_ratio']:.2f} and {vd['track_nees']:.2f}. The link_sigma rows "
                  "show how the accuracy (eq. 17) and the calibration change with tighter composition links "
                  "(default link_sigma = sigma = 1 px).", ""]
    sc = res.get("scaling")
    if sc:
        L += ["## 2. Time and memory vs the number of pairs", "",
              "all_pairs: every pair of `simulate_sequence(V, 2, step_degrees=5)`; chain3: pairs (v, v+1), (v, v+2), "
              "(v, v+3) of the first V views of `simulate_sequence(50, 2, step_degrees=1.5)`. linked = "
              "`optimize(links=('homography',))`, unlinked = `optimize(links=())`, per_pair = `fhgraph.estimate` "
              "per pair. Peak RSS = VmHWM - VmRSS before the first call; tracemalloc = Python/numpy allocations "
              "only ('-' = not measured). useful its = LM iterations until the cost is within 1e-8 (relative) of "
              "its final value. cov query = one `covariance_transfer` call on the linked result.", ""]
        steal = [f for r in sc["rows"] for f in (r.get("steal_fraction") or []) if f is not None]
        if steal:
            L += [f"This virtual machine loses CPU time to its hypervisor and other tenants (steal "
                  f"{100 * min(steal):.0f}-{100 * max(steal):.0f} % of the machine's CPU time during the runs), "
                  "so wall times can be twice "
                  "the CPU times; the CPU times (`time.process_time`, minimum over the runs) are the ones to "
                  "compare, and the fits and the plot use them.", ""]
        L += [
              "| sequence | V | pairs | mode | wall s median / min | CPU s min | CPU ms per pair | "
              "x per_pair (CPU) | "
              "LM its (useful) | links | peak RSS MiB | tracemalloc MiB | cov query s | H err px | F err px |",
              "|:---|---:|---:|:---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        base = {(r["kind"], r["views"]): r.get("cpu_s", r["time_s"])["min"] for r in sc["rows"]
                if r["mode"] == "per_pair"}
        for r in sc["rows"]:
            t = r.get("cpu_s", r["time_s"])["min"]
            its = str(r["iterations"]) + (f" ({r['useful_iterations']})" if "useful_iterations" in r else "")
            links = r.get("links", {}).get("homography", "-") if r["mode"] != "per_pair" else "-"
            b = base.get((r["kind"], r["views"]))
            cpu = r.get("cpu_s", {}).get("min")
            L.append(f"| {r['kind']} | {r['views']} | {r['pairs']} | {r['mode']} | {r['time_s']['median']:.3f} / "
                     f"{r['time_s']['min']:.3f} | {_f(cpu)} | "
                     f"{1e3 * t / r['pairs']:.1f} | {_f(t / b if b else None, '.2f')} | {its} | {links} | "
                     f"{_f(r['peak_rss_delta_mib'], '.1f')} | {_f(r['tracemalloc_peak_mib'], '.1f')} | "
                     f"{_f(r.get('covariance_query_s'))} | {r['H_err_px_mean']:.3f} | {r['F_err_px_mean']:.3f} |")
        L += ["", "Fits over V (minimum times): slope of log(time) vs log(pairs), and ms per extra pair of a "
                  "straight-line fit, for the wall time and the CPU time of the process (less disturbed by other "
                  "load on the machine):", "",
              "| sequence | mode | log-log slope (wall) | ms per pair (wall, linear fit) | log-log slope (CPU) | "
              "ms per pair (CPU, linear fit) |", "|:---|:---|---:|---:|---:|---:|"]
        for kind, fits in sc["fits"].items():
            for mode, f in fits.items():
                fc = sc.get("fits_cpu", {}).get(kind, {}).get(mode) or {}
                if f:
                    L.append(f"| {kind} | {mode} | {f['slope_log_time_vs_log_pairs']:.2f} | "
                             f"{f['ms_per_pair_linear_fit']:.1f} | "
                             f"{_f(fc.get('slope_log_time_vs_log_pairs'), '.2f')} | "
                             f"{_f(fc.get('ms_per_pair_linear_fit'), '.1f')} |")
        ic = sc.get("linked_iteration_cost")
        if ic:
            L += ["", "Cost of the linked LM itself: (linked - per_pair) CPU time / (LM iterations x pairs), i.e. CPU "
                      "ms per LM iteration and pair (a constant means linear cost per iteration):", "",
                  "| sequence | V | pairs | links | LM its | linked extra CPU s | ms per iteration per pair |",
                  "|:---|---:|---:|---:|---:|---:|---:|"]
            for q in ic:
                L.append(f"| {q['kind']} | {q['views']} | {q['pairs']} | {q['links']} | {q['iterations']} | "
                         f"{q['linked_extra_cpu_s']:.2f} | {q['ms_per_iteration_per_pair']:.2f} |")
        steps = [r for r in sc["rows"] if "lm_step_s" in r]
        if steps:
            L += ["", "The parts of one LM iteration of the linked graph, measured directly at the solution "
                      "(best of 5; "
                      "linearize = all factors with Jacobians, solve = COLAMD + multifrontal elimination of the "
                      "linearized graph, error = all factors without Jacobians), ms per pair:", "",
                  "| sequence | V | pairs | links | linearize ms | solve ms | error ms | linearize ms/pair | "
                  "solve ms/pair | error ms/pair |", "|:---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
            for r in steps:
                q = r["lm_step_s"]
                L.append(f"| {r['kind']} | {r['views']} | {r['pairs']} | {r['links']['homography']} | "
                         f"{1e3 * q['linearize']:.1f} | {1e3 * q['solve']:.1f} | {1e3 * q['error']:.1f} | "
                         f"{1e3 * q['linearize'] / r['pairs']:.2f} | {1e3 * q['solve'] / r['pairs']:.3f} | "
                         f"{1e3 * q['error'] / r['pairs']:.2f} |")
            for kind, f in sc.get("lm_step_fits", {}).items():
                L.append("")
                L.append(f"Log-log slopes vs pairs, {kind}: linearize {f['linearize']:.2f}, solve {f['solve']:.2f}, "
                         f"error {f['error']:.2f}.")
        L += ["", "![scaling](viewgraph_scaling.png)", ""]
    ov = res.get("overhead")
    if ov:
        L += ["## 2b. GTSAM's optimizer with Python factors: cost per iteration", "",
              "One Gauss-Newton iteration run by `gtsam.GaussNewtonOptimizer` (LM behaves the same) against the "
              "same work driven from Python, CPU time. Trivial graphs: M `gtsam.CustomFactor`s on one 3-vector "
              "each; 'own Values' = how many callbacks received the caller's `Values` object (the others got a "
              "fresh Python copy of all M variables).", "",
              "| factors M | graph.linearize ms | GTSAM GN iteration ms | us per factor (GTSAM) | "
              "own Values / callbacks, linearize | own Values / callbacks, GN |", "|---:|---:|---:|---:|:---|:---|"]
        for r in ov["trivial"]:
            L.append(f"| {r['factors']} | {1e3 * r['linearize_s']:.1f} | {1e3 * r['gn_iteration_s']:.1f} | "
                     f"{1e6 * r['gn_iteration_s'] / r['factors']:.0f} | "
                     f"{r['own_values_in_linearize']} / {r['callbacks_in_linearize']} | "
                     f"{r['own_values_in_gn']} / {r['callbacks_in_gn']} |")
        if "slope_trivial" in ov:
            L += ["", f"Log-log slope of the GTSAM iteration vs M: **{ov['slope_trivial']:.2f}** (2 = quadratic)."]
        if ov["linked"]:
            L += ["", "Linked chain3 graphs at their solution: GTSAM's GN iteration ((3 its - 1 it) / 2) vs one "
                      "Python-driven step (`graph.linearize(values).optimize()`, `values.retract`, `graph.error`):",
                  "", "| V | pairs | variables | factors | GTSAM GN iteration ms | Python-driven step ms | ratio | "
                  "GTSAM ms per pair |", "|---:|---:|---:|---:|---:|---:|---:|---:|"]
            for r in ov["linked"]:
                L.append(f"| {r['views']} | {r['pairs']} | {r['variables']} | {r['factors']} | "
                         f"{1e3 * r['gtsam_gn_iteration_s']:.0f} | {1e3 * r['python_gn_step_s']:.0f} | "
                         f"{r['gtsam_gn_iteration_s'] / r['python_gn_step_s']:.2f} | "
                         f"{1e3 * r['gtsam_gn_iteration_s'] / r['pairs']:.2f} |")
            if "slope_linked" in ov:
                L += ["", f"Log-log slopes vs pairs: GTSAM iteration **{ov['slope_linked']:.2f}**, Python-driven "
                          f"step {ov['slope_linked_python']:.2f}."]
        L.append("")
    mn = res.get("many")
    if mn:
        L += [f"## 3. estimate_many over {mn['pairs']} independent pairs (1-3 planes, start method "
              f"{mn['start_method']}, {mn.get('reps', 1)} round(s) in rotating order, medians)", "",
              "Wall time includes the pool's start-up and shut-down; CPU s = this process plus the pool's worker "
              "processes; steal = share of the machine's CPU time taken by the hypervisor during the run (a "
              "2-CPU machine with steal s offers about 2 (1 - s) CPUs).", "",
              "| executor | wall s | CPU s | ms per pair | speed-up vs serial | steal % | "
              "max diff F / H / e2 / rel. cost | iterations differ | agree to 1e-12 |",
              "|:---|---:|---:|---:|---:|---:|:---|---:|:---|"]
        for r in mn["rows"]:
            d = r.get("max_diff")
            dd = "-" if d is None else f"{d['F']:.1e} / {d['H']:.1e} / {d['e2']:.1e} / {d['final_cost_rel']:.1e}"
            st = [x for x in r.get("steal_fraction") or [] if x is not None]
            steal = f"{100 * np.median(st):.0f}" if st else "-"
            L.append(f"| {r['executor']} | {r['wall_s']:.2f} | {_f(r.get('cpu_s'), '.2f')} | {r['ms_per_pair']:.2f} | "
                     f"{r['speedup_vs_serial']:.2f} | {steal} | {dd} | "
                     f"{'-' if d is None else d['iterations_differ']} | "
                     f"{'reference' if d is None else ('yes' if r['agree_1e-12'] else '**NO**')} |")
        L.append("")
    pf = res.get("profile")
    if pf:
        L += [f"## Profile of one linked optimize: {pf['what']} (cProfile, {pf['total_s']:.1f} s under the "
              "profiler)", "", "cProfile inflates the Python parts relative to the C++ ones.", "",
              "| function | calls | cumulative s | own s | % of optimize |", "|:---|---:|---:|---:|---:|"]
        for ph in pf["phases"]:
            L.append(f"| {ph['phase']} | {ph['calls']} | {ph['cum_s']:.2f} | {ph['own_s']:.2f} | {ph['percent']:.1f} |")
        L.append("")
    return "\n".join(L)


def main(argv=None) -> dict:
    """Run the benchmarks; write viewgraph.md / .json / viewgraph_scaling.png into ``--out``."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="under a minute: fewer draws, sizes and pairs")
    ap.add_argument("--smoke", action="store_true", help="a few seconds, tiny sizes, no subprocesses (for the test)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--draws", type=int, default=None, help="noise draws of the calibration (default by run)")
    ap.add_argument("--many", type=int, default=None, help="pairs for estimate_many (default by run)")
    ap.add_argument("--out", type=Path, default=None,
                    help="output directory (default benchmarks/results; a temporary directory for --quick/--smoke)")
    ap.add_argument("--only", nargs="+", choices=("calibration", "scaling", "overhead", "many", "profile"),
                    default=None)
    ap.add_argument("--render", type=Path, default=None, metavar="JSON",
                    help="only re-render viewgraph.md and the plot from a saved viewgraph.json (into its directory)")
    ap.add_argument("--worker", nargs=3, metavar=("KIND", "V", "MODE"), default=None, help=argparse.SUPPRESS)
    ap.add_argument("--chain-total", type=int, default=FULL.chain_total, help=argparse.SUPPRESS)
    ap.add_argument("--reps", type=int, default=FULL.reps, help=argparse.SUPPRESS)
    ap.add_argument("--budget", type=float, default=FULL.budget_s, help=argparse.SUPPRESS)
    ap.add_argument("--no-tracemalloc", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker is not None:
        kind, V, mode = args.worker
        if mode not in MODES:
            raise ValueError(f"--worker MODE: expected one of {MODES}, got {mode!r}")
        print(json.dumps(scaling_worker(kind, int(V), mode, args.chain_total, args.reps, args.budget,
                                        not args.no_tracemalloc, args.seed)))
        return {}
    if args.render is not None:
        res = json.loads(args.render.read_text())
        if "scaling" in res:
            res["scaling"].update(scaling_fits(res["scaling"]["rows"]))
            plot_scaling(res["scaling"], args.render.parent / "viewgraph_scaling.png")
        if "calibration" in res:
            res["calibration"]["verdict"] = calibration_verdict(res["calibration"])
        args.render.write_text(json.dumps(res, indent=1, default=str))
        (args.render.parent / "viewgraph.md").write_text(markdown(res))
        return res
    if args.quick and args.smoke:
        raise ValueError("--quick, --smoke: expected at most one of them")
    run = "smoke" if args.smoke else "quick" if args.quick else "full"
    cfg = {"full": FULL, "quick": QUICK, "smoke": SMOKE}[run]
    changes = {k: v for k, v in (("draws", args.draws), ("many", args.many)) if v is not None}
    if changes:
        cfg = Config(**{**asdict(cfg), **changes})
    out_dir = args.out or (REPO / "benchmarks" / "results" if run == "full"
                           else Path(tempfile.gettempdir()) / f"fhgraph_bench_viewgraph_{run}")
    parts = set(args.only or ("calibration", "scaling", "overhead", "many", "profile"))
    res = {"meta": meta(run), "config": asdict(cfg)}
    old = out_dir / "viewgraph.json"
    if args.only and old.exists():  # re-measure some parts, keep the others of the same kind of run
        prev = json.loads(old.read_text())
        if prev.get("meta", {}).get("run") == run:
            res = {**prev, "config": asdict(cfg)}
            stamp = {"date": meta(run)["date"], "loadavg_at_start": os.getloadavg()}
            res["meta"] = {**prev["meta"],
                           "remeasured": {**prev["meta"].get("remeasured", {}), **{p: stamp for p in parts}}}
    t_all = time.perf_counter()
    if "calibration" in parts:
        print(f"calibration Monte Carlo ({cfg.draws} draws) ...", flush=True)
        t0 = time.perf_counter()
        res["calibration"] = bench_calibration(cfg, args.seed)
        res["calibration"]["wall_s"] = time.perf_counter() - t0
    if "scaling" in parts:
        print("time and memory ...", flush=True)
        res["scaling"] = bench_scaling(cfg, args.seed)
    if "overhead" in parts:
        print("GTSAM optimizer overhead with Python factors ...", flush=True)
        res["overhead"] = bench_gtsam_overhead(cfg, args.seed)
    if "many" in parts:
        print(f"estimate_many ({cfg.many} pairs) ...", flush=True)
        res["many"] = bench_many(cfg, args.seed)
    if "profile" in parts and cfg.profile:
        print("profile ...", flush=True)
        res["profile"] = profile_linked(cfg, args.seed)
    res["meta"]["wall_s" if not args.only else "wall_s_last_partial"] = time.perf_counter() - t_all
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "viewgraph.json").write_text(json.dumps(res, indent=1, default=str))
    if "scaling" in res:
        plot_scaling(res["scaling"], out_dir / "viewgraph_scaling.png")
    md = markdown(res)
    (out_dir / "viewgraph.md").write_text(md)
    print(md)
    print(f"results in {out_dir} ({time.perf_counter() - t_all:.1f} s)")
    return res


if __name__ == "__main__":
    main()
