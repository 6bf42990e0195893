"""AdelaideRMF-H: multi-plane detection (misclassification error) and F accuracy, against published methods.

Data: the 19 homography scenes of AdelaideRMF (Wong, Chin, Yu, Suter, ICCV 2011), copied with their
provenance into ``benchmarks/data/adelaidermf/`` (see its ``SOURCE.md``): per scene the SIFT matches
``x1``, ``x2`` (pixels) and hand labels (0 = gross outlier, k >= 1 = planar structure k; all planes
belong to one static scene, so one F relates them).

1. **Misclassification error** (the field's protocol). Our labels (-1 = on no plane, k >= 0 = plane k)
   become classes (-1 -> 0, k -> k + 1); class 0 (every point put on no plane, outlier or not) is
   matched to the true outlier class 0; the found planes are matched one-to-one to the true planes by
   the Hungarian algorithm (``scipy.optimize.linear_sum_assignment``) maximizing the number of shared
   points; unmatched found planes and unmatched true planes count as errors. Error = fraction of the
   N points whose matched class differs from the hand label. Each configuration runs ``--runs`` times
   (``rng`` = 0, 1, ...; OpenCV's USAC inside uses its own fixed seed); per scene the mean and the
   sample standard deviation (ddof = 1) over runs, then the mean over the scenes. Configurations:

   * **headline**: ``fhgraph.detect_planes(x1, x2, sigma=--sigma, rng=run)`` with the library's
     defaults (``PlaneDetectionOptions()``, ``min_points=8``, ``level=0.99``, ``confidence=0.999``) and
     one fixed sigma for all scenes (1 px by default), as the field reports fixed parameters;
   * the same at every sigma of ``--sigmas`` (sweep), with the defaults and with ``refit="compatible"``;
   * option variants at the headline sigma (``KNOBS``): one ``PlaneDetectionOptions`` field (or
     ``detect_planes`` argument) changed, the same for all scenes;
   * **auto sigma** (per scene, without the labels): sigma = c * s_F, with s_F = 1.4826 * the median
     Sampson distance (14) of the inliers of the robust F that ``detect_planes`` estimates at
     sigma = 1 px (the matches' noise across epipolar lines, a MAD estimate), and c fixed for all
     scenes (``--auto-factors``; homography residuals of real planes exceed the epipolar noise:
     non-planarity, lens distortion, loose hand labels);
   * ``fhgraph.estimate(x1, x2, None, sigma=--sigma)`` (automatic plane and outlier detection; its
     ``.labels``) when the installed fhgraph supports ``labels=None``, reported as unavailable
     otherwise; also with ``detection={"assignment": "gric"}`` when that option exists (full run). If
     ``estimate`` takes no ``rng`` (its detection is then seeded inside), it is called once per scene
     and that result stands for every run.

   Published means (as given in the benchmark issue, not re-run here; the protocols may differ in
   details such as the number of runs and tuning): Progressive-X 6.6 %, CONSAC 5.2 %, Barath et al.
   (CVPR 2023) 3.1 %, Nie et al. 2.9 %.

2. **Diagnostics** (use the hand labels, so they are not results; full run or ``--diagnostics``):
   "reference F" = ``detect_planes`` given the F fitted (Sampson LM) to all hand-labelled points, which
   separates errors of the robust F from errors of the plane search; "oracle planes" = every point
   assigned to the hand-labelled plane (homography by ``fhgraph.estimate_homography(method="lm")`` on
   all its labelled points) of least Sampson error (15) when below t_H = sigma^2 chi2_2(0.99), else to
   no plane, and to no plane when not an inlier of the reference F: the error left when the planes are
   known and points are assigned by their residuals alone.

3. **F accuracy** on the hand-labelled inliers (all points with label >= 1; one rigid scene), for each
   run: the Sampson distance sqrt(S_F) (``fhgraph.geometry.sampson_F``, pixels) of every labelled
   point under each F; per scene its RMS, its median and the fraction below 1 px; then the mean over
   the scenes (and the median over the scenes). Every robust method gets the same inlier bound
   sqrt(t_F) = sigma sqrt(chi2_1(0.99)) = 2.576 sigma px at the headline sigma (2.576 px at 1 px),
   confidence 0.999 and at most 10000 iterations:

   * ``ours_robust``: the F ``detect_planes`` estimates internally (``cv2.USAC_ACCURATE`` with that
     bound, then Sampson LM refinement on its inliers, ``PlaneDetectionOptions.F_refinement_rounds``
     rounds with recounts): ``fhgraph.detection.robust_F`` with ``fhgraph.front_end.refine_F``, as
     ``detect_planes`` calls it;
   * ``ours_joint``: ``fhgraph.estimate(x1[m], x2[m], labels[m], method="joint", sigma=--sigma)``, the
     joint F + H_k estimate on the detected structure: m = points on a detected plane (headline
     labels of the same run) plus the inliers of ``ours_robust`` on no plane (label -1, epipolar term);
   * ``ours_joint_planes``: the same on the detected plane points only (F from the compatible
     homographies alone);
   * ``ours_auto``: ``fhgraph.estimate(x1, x2, None, sigma=--sigma).F`` when available;
   * ``ours_default``: ``fhgraph.estimate(x1, x2, None).F`` at the library's defaults (``sigma="auto"``:
     the noise measured, planes at max(sigma, 1 px), per-plane tolerances; issue 15);
   * ``ours_auto_estimate``: the same with ``sigma="estimate"`` (the noise level measured per scene
     from the matches), when the installed fhgraph supports it;
   * ``opencv_magsac``: ``cv2.findFundamentalMat(x1, x2, cv2.USAC_MAGSAC, 2.576 sigma, 0.999, 10000)``
     (MAGSAC++ reads the threshold as an upper bound of the noise);
   * ``poselib``: ``poselib.estimate_fundamental(x1, x2, {"max_epipolar_error": 2.576 sigma,
     "max_iterations": 10000, "success_prob": 0.999, "seed": run}, {})`` (LO-RANSAC with Sampson
     error, then its default bundle adjustment: Cauchy loss);
   * ``reference``: 8-point + Sampson LM (``fhgraph.estimate(..., method="separate")``) fitted to the
     hand-labelled inliers themselves, not a method: it minimizes their sum of squared Sampson errors
     (so its RMS is about the floor), but a few badly labelled points pull it, so its median and its
     fraction within 1 px can be worse than a robust estimate's.

Results: ``benchmarks/results/adelaide.md`` and ``adelaide.json`` (full run). Run from the
repository root::

    PYTHONPATH=. python3 benchmarks/bench_adelaide.py            # full run, 5 runs (a few minutes)
    PYTHONPATH=. python3 benchmarks/bench_adelaide.py --quick    # < 1 minute, results to a temp dir
    PYTHONPATH=. python3 benchmarks/bench_adelaide.py --scenes elderhallb bonhall --runs 2
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import inspect
import json
import math
import os
import platform
import re
import sys
import tempfile
import time
import warnings
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy.optimize import linear_sum_assignment  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import fhgraph  # noqa: E402
from fhgraph.geometry import sampson_F, sampson_H  # noqa: E402
from fhgraph import detection  # noqa: E402
from fhgraph.detection import PlaneDetectionOptions, inlier_thresholds  # noqa: E402
from fhgraph.front_end import refine_F  # noqa: E402

DATA = REPO / "benchmarks" / "data" / "adelaidermf"

#: published mean misclassification errors (%) on AdelaideRMF-H, as given in the benchmark issue
PUBLISHED = {
    "Progressive-X (Barath and Matas, ICCV 2019)": 6.6,
    "CONSAC (Kluger et al., CVPR 2020)": 5.2,
    "Barath et al. (CVPR 2023)": 3.1,
    "Nie et al.": 2.9,
}

SIGMAS = (0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0)
AUTO_FACTORS = (2.0, 3.0, 4.0)
#: option variants at the headline sigma: (name, PlaneDetectionOptions fields, detect_planes arguments)
KNOBS = (
    ("refit=compatible", {"refit": "compatible"}, {}),
    ("labelling=nearest (no energy step)", {"labelling": "nearest"}, {}),
    ("labelling=nearest, refit=compatible (the defaults before the energy step)",
     {"labelling": "nearest", "refit": "compatible"}, {}),
    ("smoothness=0.5", {"smoothness": 0.5}, {}),
    ("smoothness=2", {"smoothness": 2.0}, {}),
    ("label_cost=20", {"label_cost": 20.0}, {}),
    ("label_cost=80", {"label_cost": 80.0}, {}),
    ("neighbours=6", {"neighbours": 6}, {}),
    ("neighbours=15", {"neighbours": 15}, {}),
    ("local_samples=100", {"local_samples": 100}, {}),
    ("local_samples=1000", {"local_samples": 1000}, {}),
    ("compatible=False (4-point DLT samples)", {"compatible": False}, {}),
    ("F_method=magsac", {"F_method": "magsac"}, {}),
    ("F_refinement_rounds=0", {"F_refinement_rounds": 0}, {}),
    ("max_nfa=None", {"max_nfa": None}, {}),
    ("level=0.999", {}, {"level": 0.999}),
    ("confidence=0.99", {}, {"confidence": 0.99}),
    ("min_points=12", {}, {"min_points": 12}),
)
F_METHODS = ("ours_robust", "ours_joint", "ours_joint_planes", "ours_auto", "ours_auto_estimate", "ours_default",
             "opencv_magsac",
             "poselib", "reference")
CONFIDENCE = 0.999
F_ITERATIONS = 10_000


# -- data and scoring ------------------------------------------------------------------------------

def scene_names() -> list[str]:
    """The H-set scene names in ``scenes.csv`` order (19)."""
    with open(DATA / "scenes.csv", newline="") as f:
        return [row["scene"] for row in csv.DictReader(f) if row["set"] == "H"]


def load_scene(name: str):
    """(x1 (N, 2), x2 (N, 2) pixels, labels (N,) int: 0 = outlier, k >= 1 = plane k) of one H scene."""
    a = np.loadtxt(DATA / "H" / f"{name}.txt", comments="#")
    if a.ndim != 2 or a.shape[1] != 6:
        raise ValueError(f"{name}.txt: expected 6 columns x1 y1 x2 y2 label score, got shape {a.shape}")
    return a[:, 0:2].copy(), a[:, 2:4].copy(), a[:, 4].astype(np.int64)


def misclassification(found: np.ndarray, true: np.ndarray) -> float:
    """Fraction of points misclassified under the best one-to-one matching of found to true planes.

    Args:
        found: (N,) ints, -1 = on no plane (class 0), k >= 0 = found plane k (class k + 1).
        true: (N,) ints, 0 = outlier, k >= 1 = true plane k.

    Class 0 is matched to class 0; found planes to true planes by maximum overlap (Hungarian).
    """
    f = np.where(np.asarray(found) < 0, 0, np.asarray(found) + 1)
    t = np.asarray(true)
    C = np.zeros((int(f.max()) + 1, int(t.max()) + 1), dtype=np.int64)
    np.add.at(C, (f, t), 1)
    correct = C[0, 0]
    if C.shape[0] > 1 and C.shape[1] > 1:
        r, c = linear_sum_assignment(-C[1:, 1:])
        correct += C[1:, 1:][r, c].sum()
    return 1.0 - float(correct) / len(t)


def robust_F(x1, x2, sigma: float, options: PlaneDetectionOptions | None = None):
    """The F that ``detect_planes(x1, x2, sigma=sigma, options=options)`` estimates internally, or None.

    This calls the function that detect_planes calls, with the same arguments (inlier bound
    t_F = sigma^2 chi2_1(0.99), confidence 0.999, F refined by ``fhgraph.front_end.refine_F``).
    """
    t_F, _ = inlier_thresholds(sigma, 0.99)
    return detection.robust_F(x1, x2, t_F, CONFIDENCE, options or PlaneDetectionOptions(), refine_F)


def auto_sigma(x1, x2, factor: float) -> float:
    """Per-scene sigma without labels: factor * 1.4826 * median Sampson distance of the robust-F inliers."""
    F = robust_F(x1, x2, 1.0)
    if F is None:
        return 1.0 * factor
    d = np.sqrt(sampson_F(F, x1, x2))
    t_F, _ = inlier_thresholds(1.0, 0.99)
    return float(factor * 1.4826 * np.median(d[d < math.sqrt(t_F)]))


def auto_available() -> tuple[bool, str]:
    """Whether ``fhgraph.estimate(x1, x2, None)`` works in this install, and why not."""
    x1, x2, _ = load_scene("sene")
    try:
        _call_auto(x1, x2, 1.0, 0)
    except NotImplementedError as e:
        return False, f"NotImplementedError: {e}"
    except Exception as e:  # noqa: BLE001 - any failure means it cannot be benchmarked
        return False, f"{type(e).__name__}: {e}"
    return True, ""


def _estimate_params() -> set:
    try:
        return set(inspect.signature(fhgraph.estimate).parameters)
    except (TypeError, ValueError):
        return set()


def _estimate_sigma_supported() -> bool:
    """Whether the installed fhgraph takes sigma="estimate" with labels=None (this version does)."""
    x = np.random.default_rng(0).uniform(0, 100, (4, 2))
    try:
        fhgraph.estimate(x, x, None, sigma="estimate")
    except fhgraph.DegenerateError:
        return True  # too few matches: the option itself is accepted
    except ValueError:
        return False
    return True


def auto_takes_rng() -> bool:
    """Whether ``fhgraph.estimate`` has an ``rng`` argument (else its detection is seeded inside)."""
    return "rng" in _estimate_params()


def _call_auto(x1, x2, sigma, run, detection=None):
    """``fhgraph.estimate(x1, x2, None, sigma=sigma)``, with ``rng=run`` when it takes one."""
    kwargs = {"sigma": sigma}
    if auto_takes_rng():
        kwargs["rng"] = run
    if detection is not None:
        kwargs["detection"] = detection
    return fhgraph.estimate(x1, x2, None, **kwargs)


class _AutoCache:
    """estimate(labels=None) results per (scene, run, variant); one call per scene when it takes no rng."""

    def __init__(self, sigma):
        self.sigma, self.store, self.errors = sigma, {}, {}

    def get(self, scene, x1, x2, run, variant=None, detection=None):
        """The result, or None when the call failed (the failure is kept in ``self.errors``)."""
        key = (scene, run if auto_takes_rng() else 0, variant)
        if key not in self.store:
            try:
                self.store[key] = _call_auto(x1, x2, self.sigma, run, detection)
            except ValueError as e:  # DegenerateError included: the data, not the benchmark
                self.store[key] = None
                self.errors[f"{scene} run {key[1]} {variant or 'default'}"] = f"{type(e).__name__}: {e}"
        return self.store[key]

    def labels(self, scene, x1, x2, run, variant=None, detection=None) -> np.ndarray:
        """Its labels; all -1 (every point on no plane) when the call failed."""
        r = self.get(scene, x1, x2, run, variant, detection)
        return np.full(len(x1), -1) if r is None else np.asarray(r.labels)


# -- runs ------------------------------------------------------------------------------------------

def detect(x1, x2, sigma, run, fields=None, args=None) -> np.ndarray:
    opts = PlaneDetectionOptions(**fields) if fields else None
    return fhgraph.detect_planes(x1, x2, sigma=sigma, rng=run, options=opts, **(args or {}))


def _summary(err: np.ndarray, planes: np.ndarray) -> dict:
    """err, planes: (runs,) -> per-scene summary."""
    return {"errors": [float(e) for e in err], "mean": float(err.mean()),
            "std": float(err.std(ddof=1)) if len(err) > 1 else 0.0,
            "planes_found_mean": float(planes.mean())}


def run_config(scenes, data, runs, fn) -> dict:
    """fn(scene, x1, x2, run) -> labels; per scene summaries and the mean over scenes (also per run)."""
    per = {}
    by_run = np.zeros((len(scenes), runs))
    t0 = time.perf_counter()
    for i, s in enumerate(scenes):
        x1, x2, lab = data[s]
        err, planes = np.zeros(runs), np.zeros(runs)
        for r in range(runs):
            L = fn(s, x1, x2, r)
            err[r] = misclassification(L, lab)
            planes[r] = int(L.max()) + 1 if (L >= 0).any() else 0
        per[s] = _summary(err, planes)
        by_run[i] = err
    scene_means = by_run.mean(axis=1)
    run_means = by_run.mean(axis=0)
    return {"scenes": per, "mean": float(scene_means.mean()), "median": float(np.median(scene_means)),
            "worst": max(per, key=lambda s: per[s]["mean"]),
            "std_over_runs": float(run_means.std(ddof=1)) if runs > 1 else 0.0,
            "run_means": [float(v) for v in run_means], "wall_s": time.perf_counter() - t0}


def _oracle_labels(E, S_F, sigma) -> np.ndarray:
    """Each point to the true plane of least Sampson error (15) E (planes, N) if below t_H and an inlier
    of the reference F (S_F (N,) below t_F), else -1."""
    t_F, t_H = inlier_thresholds(sigma, 0.99)
    a = np.argmin(E, axis=0)
    a[(E.min(axis=0) >= t_H) | (S_F >= t_F)] = -1
    return a


def diagnostics(scenes, data, sigma, runs, sigmas) -> dict:
    """Reference-F detection and oracle-plane assignment (both use the hand labels)."""
    from fhgraph import estimate_homography

    t_F, _ = inlier_thresholds(sigma, 0.99)
    ref_F, oracle, pre = {}, {}, {}
    for s in scenes:
        x1, x2, lab = data[s]
        on = lab > 0
        ref_F[s] = fhgraph.estimate(x1[on], x2[on], np.full(int(on.sum()), -1), method="separate").F
        Hs = [estimate_homography(x1[lab == k], x2[lab == k], method="lm").H for k in range(1, lab.max() + 1)]
        E = np.stack([sampson_H(H, x1, x2) for H in Hs])
        S_F = sampson_F(ref_F[s], x1, x2)
        pre[s] = (E, S_F)
        oracle[s] = {"error": misclassification(_oracle_labels(E, S_F, sigma), lab),
                     "labelled_within_tF_of_reference_F": float(np.mean(S_F[on] < t_F)),
                     "outliers_within_tF_of_reference_F": float(np.mean(S_F[~on] < t_F)) if (~on).any() else 0.0,
                     "plane_points_nearest_other_plane": float(np.mean(np.argmin(E[:, on], axis=0) + 1 != lab[on]))}
    floor = {f"{v:g}": float(np.mean([misclassification(_oracle_labels(*pre[s], v), data[s][2]) for s in scenes]))
             for v in sorted(set(sigmas) | {sigma})}
    per = {}
    for s in scenes:
        x1, x2, lab = data[s]
        err = np.array([misclassification(fhgraph.detect_planes(x1, x2, sigma=sigma, F=ref_F[s], rng=r), lab)
                        for r in range(runs)])
        per[s] = _summary(err, np.zeros(runs))
    with_ref = {"scenes": per, "mean": float(np.mean([per[s]["mean"] for s in scenes]))}
    return {"reference_F_detection": with_ref, "oracle_planes": oracle,
            "oracle_planes_mean": float(np.mean([oracle[s]["error"] for s in scenes])),
            "oracle_planes_mean_by_sigma": floor}


@contextlib.contextmanager
def _published_copies():
    """The data set holds 604 exact copies of matches (SIFT keypoints with several orientations at one
    position), kept as published: the labelled estimates' warning about them is silenced here."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"x1, x2: \d+ of \d+ matches repeat another exactly",
                                category=UserWarning)
        yield


def f_accuracy(scenes, data, sigma, runs, headline_labels, auto_cache, estimate_cache=None, default_cache=None) -> dict:
    """Sampson distances of the hand-labelled inliers under each method's F (see the module docstring)."""
    import cv2
    import poselib

    t_F, _ = inlier_thresholds(sigma, 0.99)
    thr = math.sqrt(t_F)
    pl_opts = {"max_epipolar_error": thr, "max_iterations": F_ITERATIONS, "success_prob": CONFIDENCE}
    unknown = sorted(set(pl_opts) - set(poselib.RansacOptions()))
    if unknown:  # PoseLib ignores unknown keys silently
        raise ValueError(f"poselib ransac options: unknown key(s) {unknown}")
    methods = [m for m in F_METHODS if (m != "ours_auto" or auto_cache is not None)
               and (m != "ours_auto_estimate" or estimate_cache is not None)
               and (m != "ours_default" or default_cache is not None)]
    out = {m: {} for m in methods}
    failures = {m: [] for m in methods}
    for s in scenes:
        x1, x2, lab = data[s]
        on = lab > 0
        rows = {m: [] for m in methods}
        F_rob = robust_F(x1, x2, sigma)
        with _published_copies():
            F_ref = fhgraph.estimate(x1[on], x2[on], np.full(int(on.sum()), -1), method="separate").F
        for r in range(runs):
            L = headline_labels[s][r]
            Fs = {"ours_robust": F_rob, "reference": F_ref}
            f_in = np.zeros(len(x1), bool) if F_rob is None else sampson_F(F_rob, x1, x2) < t_F
            for name, m in (("ours_joint", (L >= 0) | f_in), ("ours_joint_planes", L >= 0)):
                try:
                    with _published_copies():
                        Fs[name] = fhgraph.estimate(x1[m], x2[m], L[m], method="joint", sigma=sigma).F
                except (ValueError, NotImplementedError) as e:  # DegenerateError is a ValueError
                    Fs[name] = None
                    failures[name].append(f"{s} run {r}: {type(e).__name__}: {e}")
            if auto_cache is not None:
                res = auto_cache.get(s, x1, x2, r)
                Fs["ours_auto"] = None if res is None else res.F
                if res is None:
                    failures["ours_auto"].append(f"{s} run {r}: estimate(x1, x2, None) failed")
            if estimate_cache is not None:
                res = estimate_cache.get(s, x1, x2, r)
                Fs["ours_auto_estimate"] = None if res is None else res.F
                if res is None:
                    failures["ours_auto_estimate"].append(f"{s} run {r}: estimate(x1, x2, None, sigma='estimate') failed")
            if default_cache is not None:
                res = default_cache.get(s, x1, x2, r)
                Fs["ours_default"] = None if res is None else res.F
                if res is None:
                    failures["ours_default"].append(f"{s} run {r}: estimate(x1, x2, None) failed")
            F_cv, _ = cv2.findFundamentalMat(x1, x2, cv2.USAC_MAGSAC, thr, CONFIDENCE, F_ITERATIONS)
            Fs["opencv_magsac"] = F_cv[:3] if F_cv is not None and F_cv.shape[0] >= 3 else None
            F_pl, _ = poselib.estimate_fundamental(x1, x2, {**pl_opts, "seed": r}, {})
            Fs["poselib"] = F_pl
            for m in methods:
                F = Fs[m]
                if F is None or not np.all(np.isfinite(F)):
                    if m in ("ours_robust", "opencv_magsac", "poselib"):
                        failures[m].append(f"{s} run {r}: no F")
                    rows[m].append(None)
                    continue
                d = np.sqrt(sampson_F(F, x1[on], x2[on]))
                rows[m].append((float(np.sqrt(np.mean(d**2))), float(np.median(d)), float(np.mean(d < 1.0))))
        for m in methods:
            ok = [v for v in rows[m] if v is not None]
            if not ok:
                out[m][s] = None
                continue
            a = np.array(ok)
            out[m][s] = {"rms": float(a[:, 0].mean()), "median": float(a[:, 1].mean()),
                         "within_1px": float(a[:, 2].mean()), "runs_ok": len(ok)}
    summary = {}
    for m in methods:
        vals = [v for v in out[m].values() if v is not None]
        if not vals:
            summary[m] = None
            continue
        summary[m] = {k: float(np.mean([v[k] for v in vals])) for k in ("rms", "median", "within_1px")}
        summary[m].update({f"{k}_median_over_scenes": float(np.median([v[k] for v in vals]))
                           for k in ("rms", "median", "within_1px")})
        summary[m]["scenes_ok"] = len(vals)
    return {"threshold_px": thr, "confidence": CONFIDENCE, "max_iterations": F_ITERATIONS,
            "scenes": out, "summary": summary, "failures": failures}


# -- report ----------------------------------------------------------------------------------------

def meta(run: str, args) -> dict:
    import cv2
    import poselib

    try:
        cpu = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        cpu = platform.processor()
    return {"run": run, "date": time.strftime("%Y-%m-%d %H:%M:%S"), "cpu": cpu, "cpus": os.cpu_count(),
            "python": platform.python_version(), "numpy": np.__version__, "opencv": cv2.__version__,
            "poselib": getattr(poselib, "__version__", "?"), "fhgraph": fhgraph.__version__,
            "runs": args.runs, "sigma": args.sigma}


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.2f}"


def markdown(res: dict) -> str:
    m, det = res["meta"], res["detection"]
    scenes = res["scenes"]
    head = det["headline"]
    L = ["# AdelaideRMF-H benchmark: multi-plane detection and F accuracy", "",
         f"{m['date']} ({m['run']} run), {m['cpu']} ({m['cpus']} CPUs), Python {m['python']}, numpy {m['numpy']}, "
         f"OpenCV {m['opencv']}, PoseLib {m['poselib']}, fhgraph {m['fhgraph']}. Produced by "
         "`benchmarks/bench_adelaide.py` (its docstring defines every number). "
         f"{len(scenes)} scenes, {m['runs']} runs each (rng = 0..{m['runs'] - 1}).", ""]
    L += ["## 1. Misclassification error (%)", "",
          f"**Headline: fhgraph.detect_planes, library defaults, one fixed sigma = {m['sigma']:g} px for all scenes: "
          f"mean {100 * head['mean']:.2f} % over {len(scenes)} scenes** (std over runs of that mean "
          f"{100 * head['std_over_runs']:.2f}; median scene {100 * head['median']:.2f} %).", "",
          "The defaults of the energy labelling (smoothness 1, 10 neighbours, label cost 40, 150 local samples of which "
          "at most 30 become labels) and "
          "the DLT refits were chosen after single runs of a small grid of settings on these same scenes, so the "
          "headline is somewhat optimistic; the option rows below show how much each setting moves the mean.", ""]
    auto = res["auto_estimate"]
    if auto["available"]:
        fails = auto.get("failures") or {}
        note = f"{len(fails)} failed call(s) (scored as all points on no plane; see the JSON); " if fails else ""
        note += "benchmarked (column 'estimate(None)')" + (
            "." if auto["takes_rng"] else "; it takes no rng (its detection is seeded inside), so it ran once per "
            "scene and its std over runs is 0.")
    else:
        note = f"not available in this install ({auto['reason']}), so not benchmarked."
    L += [f"`fhgraph.estimate(x1, x2, None, sigma={m['sigma']:g})`: {note}", ""]
    dflt = det.get("estimate(None), defaults (sigma=auto)")
    if dflt is not None:
        L += [f"**`fhgraph.estimate(x1, x2, None)` at the library's defaults (sigma='auto', issue 15): mean "
              f"{100 * dflt['mean']:.2f} % over {len(scenes)} scenes** (std over runs of that mean "
              f"{100 * dflt['std_over_runs']:.2f}; median scene {100 * dflt['median']:.2f} %; target 4 %).", ""]
    extra = [k for k in det if re.fullmatch(r"sigma=[0-9.]+", k) and k != f"sigma={m['sigma']:g}"]
    if f"sigma={m['sigma']:g}, refit=compatible" in det:
        extra.append(f"sigma={m['sigma']:g}, refit=compatible")
    auto_keys = [k for k in det if k.startswith("auto")]
    hdr = ["scene", "N", "planes", "outliers", f"detect sigma={m['sigma']:g} mean ± std", "planes found"]
    hdr += extra + auto_keys
    if "estimate(None)" in det:
        hdr.append("estimate(None)")
    L += ["| " + " | ".join(hdr) + " |", "|" + "|".join([":---"] + ["---:"] * (len(hdr) - 1)) + "|"]
    for s in scenes:
        info = res["scene_info"][s]
        h = head["scenes"][s]
        row = [s, str(info["N"]), str(info["planes"]), str(info["outliers"]),
               f"{100 * h['mean']:.2f} ± {100 * h['std']:.2f}", f"{h['planes_found_mean']:.1f}"]
        row += [_pct(det[k]["scenes"][s]["mean"]) for k in extra + auto_keys]
        if "estimate(None)" in det:
            row.append(f"{100 * det['estimate(None)']['scenes'][s]['mean']:.2f}")
        L.append("| " + " | ".join(row) + " |")
    row = ["**mean**", "", "", "", f"**{100 * head['mean']:.2f}**", ""] + [_pct(det[k]["mean"]) for k in extra + auto_keys]
    if "estimate(None)" in det:
        row.append(_pct(det["estimate(None)"]["mean"]))
    L += ["| " + " | ".join(row) + " |", "",
          "Columns after 'planes found': mean over runs (%) of other configurations (see the next tables); per-run "
          "values of every configuration in the JSON.", ""]
    if auto_keys:
        L += ["Auto sigma per scene (c * s_F): " + "; ".join(
            f"{k}: " + ", ".join(f"{s} {det[k]['sigma_per_scene'][s]:.2f}" for s in scenes) for k in auto_keys[:1]), ""]
    L += ["### Against published methods (mean over the 19 scenes)", ""]
    if len(scenes) != 19:
        L += [f"**This run covers {len(scenes)} of the 19 scenes: its means are not comparable with these.**", ""]
    L += ["| method | mean error % |", "|:---|---:|"]
    rows = [(k, v) for k, v in PUBLISHED.items()]
    rows.append((f"**fhgraph.detect_planes, sigma = {m['sigma']:g} px, defaults (this run)**", 100 * head["mean"]))
    best = min((k for k in det if k != "headline"), key=lambda k: det[k]["mean"], default=None)
    if best is not None:
        rows.append((f"fhgraph, best configuration of this page ({best}; chosen on these scenes, optimistic)",
                     100 * det[best]["mean"]))
    for k, v in sorted(rows, key=lambda kv: -kv[1]):
        L.append(f"| {k} | {v:.2f} |")
    L += ["", "Published numbers as given in the benchmark issue (not re-run here; their protocols may differ).", ""]
    L += ["### All configurations", "",
          "| configuration | mean % | median scene % | worst scene | std over runs | wall s |", "|:---|---:|---:|:---|---:|---:|"]
    for k, v in det.items():
        w = v["worst"]
        L.append(f"| {k} | {100 * v['mean']:.2f} | {100 * v['median']:.2f} | {w} ({100 * v['scenes'][w]['mean']:.1f}) | "
                 f"{100 * v['std_over_runs']:.2f} | {v['wall_s']:.1f} |")
    L.append("")
    if "diagnostics" in res:
        dg = res["diagnostics"]
        L += [f"## 2. Diagnostics at sigma = {m['sigma']:g} px (use the hand labels; not results)", "",
              f"Mean: headline {100 * head['mean']:.2f} %, detect_planes given the reference F "
              f"{100 * dg['reference_F_detection']['mean']:.2f} %, oracle planes (residual-only assignment to the "
              f"true planes' homographies) {100 * dg['oracle_planes_mean']:.2f} %.", "",
              "Oracle planes (mean %) against the detector at each sigma: " + "; ".join(
                  f"sigma {k}: oracle {100 * v:.2f} / detect_planes "
                  + _pct(det.get(f"sigma={k}", head if float(k) == m["sigma"] else {}).get("mean"))
                  for k, v in dg["oracle_planes_mean_by_sigma"].items()) + ".", "",
              "| scene | headline % | reference F % | oracle planes % | labelled within t_F of ref. F | "
              "outliers within t_F of ref. F | plane points nearer another plane's H |", "|:---|---:|---:|---:|---:|---:|---:|"]
        for s in scenes:
            o = dg["oracle_planes"][s]
            L.append(f"| {s} | {100 * head['scenes'][s]['mean']:.2f} | {100 * dg['reference_F_detection']['scenes'][s]['mean']:.2f} | "
                     f"{100 * o['error']:.2f} | {o['labelled_within_tF_of_reference_F']:.2f} | "
                     f"{o['outliers_within_tF_of_reference_F']:.2f} | {o['plane_points_nearest_other_plane']:.3f} |")
        L.append("")
    fa = res["f_accuracy"]
    L += ["## 3. F accuracy on the hand-labelled inliers", "",
          f"Same bound for every robust method: {fa['threshold_px']:.3f} px (sqrt(t_F) at sigma = {m['sigma']:g} px), "
          f"confidence {fa['confidence']}, at most {fa['max_iterations']} iterations. Sampson distance of all points "
          "labelled >= 1, pixels; mean over scenes (median over scenes in brackets). `reference` is least squares on "
          "the evaluation points themselves (about the floor of the RMS; its median is pulled by badly labelled "
          "points). `estimate(x1, x2, None)` reports no F where one homography holds the matches and the others show "
          "no parallax (`Status.HOMOGRAPHY_ONLY`: a single-plane scene, where any F = [e2]x H fits the labelled "
          "points); such scenes are left out of its rows (the scenes column).", "",
          "| method | RMS px | median px | within 1 px | scenes |", "|:---|---:|---:|---:|---:|"]
    for meth, v in fa["summary"].items():
        if v is None:
            L.append(f"| {meth} | - | - | - | 0 |")
            continue
        L.append(f"| {meth} | {v['rms']:.3f} ({v['rms_median_over_scenes']:.3f}) | {v['median']:.3f} "
                 f"({v['median_median_over_scenes']:.3f}) | {v['within_1px']:.3f} ({v['within_1px_median_over_scenes']:.3f}) "
                 f"| {v['scenes_ok']} |")
    L += ["", "Per scene: median px / fraction within 1 px (RMS in the JSON).", "",
          "| scene | " + " | ".join(fa["summary"]) + " |", "|:---|" + "---:|" * len(fa["summary"])]
    for s in scenes:
        cells = []
        for meth in fa["summary"]:
            v = fa["scenes"][meth].get(s)
            cells.append("-" if v is None else f"{v['median']:.2f} / {v['within_1px']:.2f}")
        L.append(f"| {s} | " + " | ".join(cells) + " |")
    fails = {k: v for k, v in fa["failures"].items() if v}
    L += ["", "Failures: " + ("none" if not fails else "; ".join(f"{k}: {len(v)} ({v[0]})" for k, v in fails.items())), ""]
    return "\n".join(L)


# -- main ------------------------------------------------------------------------------------------

def main(argv=None) -> dict:
    """Run the benchmark; write adelaide.md / adelaide.json into ``--out``."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=None,
                    help="runs per scene and configuration, rng = 0..runs-1 (default 5; 2 with --quick)")
    ap.add_argument("--scenes", nargs="+", default=None, help="subset of the 19 H scenes (default: all)")
    ap.add_argument("--sigma", type=float, default=1.0, help="the headline fixed sigma, pixels (default 1)")
    ap.add_argument("--sigmas", type=float, nargs="*", default=None, help=f"sigma sweep (default {SIGMAS})")
    ap.add_argument("--auto-factors", type=float, nargs="*", default=None,
                    help=f"factors c of the automatic per-scene sigma (default {AUTO_FACTORS})")
    ap.add_argument("--quick", action="store_true", help="under a minute: 2 runs, no sweep, knobs or diagnostics")
    ap.add_argument("--diagnostics", action="store_true", help="also in a quick run: the label-using diagnostics")
    ap.add_argument("--out", type=Path, default=None,
                    help="output directory (default benchmarks/results; a temporary directory for --quick)")
    args = ap.parse_args(argv)
    all_scenes = scene_names()
    scenes = args.scenes or all_scenes
    bad = [s for s in scenes if s not in all_scenes]
    if bad:
        raise ValueError(f"--scenes: unknown scene(s) {bad}; expected some of {all_scenes}")
    if args.runs is None:
        args.runs = 2 if args.quick else 5
    if args.runs < 1:
        raise ValueError(f"--runs: expected an integer >= 1, got {args.runs}")
    if not (math.isfinite(args.sigma) and args.sigma > 0):
        raise ValueError(f"--sigma: expected a positive number of pixels, got {args.sigma}")
    run = "quick" if args.quick else "full"
    sigmas = args.sigmas if args.sigmas is not None else (() if args.quick else SIGMAS)
    factors = args.auto_factors if args.auto_factors is not None else ((3.0,) if args.quick else AUTO_FACTORS)
    out_dir = args.out or (REPO / "benchmarks" / "results" if run == "full"
                           else Path(tempfile.gettempdir()) / "fhgraph_bench_adelaide_quick")
    t_all = time.perf_counter()
    data = {s: load_scene(s) for s in scenes}
    res = {"meta": meta(run, args), "scenes": scenes,
           "scene_info": {s: {"N": len(data[s][2]), "planes": int(data[s][2].max()),
                              "outliers": int((data[s][2] == 0).sum())} for s in scenes},
           "published": PUBLISHED, "detection": {}}
    det = res["detection"]
    sig = args.sigma
    print(f"headline: detect_planes sigma={sig:g}, {args.runs} runs ...", flush=True)
    labels_store = {s: {} for s in scenes}

    def headline_fn(s, x1, x2, r):
        labels_store[s][r] = detect(x1, x2, sig, r)
        return labels_store[s][r]

    det["headline"] = run_config(scenes, data, args.runs, headline_fn)
    for s_ in sigmas:
        key = f"sigma={s_:g}"
        if math.isclose(s_, sig):
            det[key] = det["headline"]
            continue
        print(f"sweep: {key} ...", flush=True)
        det[key] = run_config(scenes, data, args.runs, lambda _, x1, x2, r, s_=s_: detect(x1, x2, s_, r))
    if not args.quick:
        for s_ in sigmas:
            key = f"sigma={s_:g}, refit=compatible"
            print(f"sweep: {key} ...", flush=True)
            det[key] = run_config(scenes, data, args.runs,
                                  lambda _, x1, x2, r, s_=s_: detect(x1, x2, s_, r, {"refit": "compatible"}))
        for name, fields, kw in KNOBS:
            if name == "refit=compatible" and any(math.isclose(v, sig) for v in sigmas):
                continue  # already in the refit=compatible sweep
            key = f"sigma={sig:g}, {name}"
            print(f"knob: {key} ...", flush=True)
            det[key] = run_config(scenes, data, args.runs,
                                  lambda _, x1, x2, r, f=fields, k=kw: detect(x1, x2, sig, r, f, k))
    for c in factors:
        key = f"auto sigma c={c:g}"
        print(f"{key} ...", flush=True)
        per_scene = {s: auto_sigma(data[s][0], data[s][1], c) for s in scenes}
        det[key] = run_config(scenes, data, args.runs,
                              lambda s, x1, x2, r, ps=per_scene: detect(x1, x2, ps[s], r))
        det[key]["sigma_per_scene"] = per_scene
    ok, reason = auto_available()
    res["auto_estimate"] = {"available": ok, "reason": reason, "takes_rng": ok and auto_takes_rng()}
    cache = _AutoCache(sig)
    if ok:
        print("fhgraph.estimate(x1, x2, None) ...", flush=True)
        det["estimate(None)"] = run_config(scenes, data, args.runs,
                                           lambda s, x1, x2, r: cache.labels(s, x1, x2, r))
        estimate_cache = _AutoCache("estimate") if _estimate_sigma_supported() else None
        if estimate_cache is not None:
            print("fhgraph.estimate(x1, x2, None, sigma='estimate') ...", flush=True)
            det["estimate(None), sigma=estimate"] = run_config(scenes, data, args.runs,
                                                               lambda s, x1, x2, r: estimate_cache.labels(s, x1, x2, r))
            res["auto_estimate"]["sigma_estimated"] = {
                s: float(np.mean([estimate_cache.get(s, *data[s][:2], r).sigma for r in range(args.runs)
                                  if estimate_cache.get(s, *data[s][:2], r) is not None] or [float("nan")]))
                for s in scenes}
        default_cache = _AutoCache("auto") if "planes" in _estimate_params() else None
        if default_cache is not None:
            print("fhgraph.estimate(x1, x2, None) at the defaults (sigma='auto') ...", flush=True)
            det["estimate(None), defaults (sigma=auto)"] = run_config(
                scenes, data, args.runs, lambda s, x1, x2, r: default_cache.labels(s, x1, x2, r))
        fields = {f.name for f in dataclasses.fields(PlaneDetectionOptions)}
        if not args.quick and "assignment" in fields and "detection" in _estimate_params():
            print("fhgraph.estimate(x1, x2, None, detection={'assignment': 'gric'}) ...", flush=True)
            det["estimate(None), assignment=gric"] = run_config(
                scenes, data, args.runs, lambda s, x1, x2, r: cache.labels(s, x1, x2, r, "gric", {"assignment": "gric"}))
    if args.diagnostics or not args.quick:
        print("diagnostics ...", flush=True)
        res["diagnostics"] = diagnostics(scenes, data, sig, args.runs, sigmas)
    print("F accuracy ...", flush=True)
    res["f_accuracy"] = f_accuracy(scenes, data, sig, args.runs, labels_store, cache if ok else None,
                                   estimate_cache if ok else None, default_cache if ok else None)
    res["auto_estimate"]["failures"] = cache.errors
    res["meta"]["wall_s"] = time.perf_counter() - t_all
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "adelaide.json").write_text(json.dumps(res, indent=1, default=str))
    md = markdown(res)
    (out_dir / "adelaide.md").write_text(md)
    print(md)
    print(f"results in {out_dir} ({res['meta']['wall_s']:.1f} s)")
    return res


if __name__ == "__main__":
    main()
