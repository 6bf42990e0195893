"""Smoke test of examples/simulation.py (the paper's Fig. 3 experiment) with 2 trials per setting."""

import csv
import importlib.util
import math
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "simulation.py"


def load_example():
    spec = importlib.util.spec_from_file_location("example_simulation", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_simulation_smoke(tmp_path):
    mod = load_example()
    mod.main(["--trials", "2", "--out", str(tmp_path), "--quiet"])
    for name in ("simulation.png", "simulation.csv", "simulation.md"):
        assert (tmp_path / name).stat().st_size > 0, name
    with open(tmp_path / "simulation.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4 * 5 * 3
    assert {(int(r["n_planes"]), float(r["sigma"]), r["method"]) for r in rows} == {
        (n, s, m) for n in (1, 2, 3, 4) for s in (0.5, 1.0, 1.5, 2.0, 2.5) for m in ("joint", "separate", "linear")}
    for r in rows:
        for key in ("H_median", "H_mean", "F_median", "F_mean", "compat_median"):
            assert math.isfinite(float(r[key])), (r, key)
            assert float(r[key]) >= 0.0
        assert int(r["trials"]) == 2
    joint = [float(r["compat_median"]) for r in rows if r["method"] == "joint"]
    separate = [float(r["compat_median"]) for r in rows if r["method"] == "separate"]
    assert max(joint) < 1e-10 < min(separate)
    assert (tmp_path / "simulation.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for r in rows:
        if r["method"] == "joint":
            lo, hi = float(r["F_ratio_lo"]), float(r["F_ratio_hi"])
            assert 0.0 < lo <= hi and math.isfinite(hi)
            assert float(r["H_ratio_lo"]) <= float(r["H_ratio_hi"])
            assert 0 <= int(r["F_joint_better"]) <= 2
        else:
            assert r["F_ratio_lo"] == ""


def test_paired_ratio_interval_exact_ratio_and_coverage():
    """The bootstrap interval of a ratio of medians: a constant ratio gives a zero-width interval at
    it. For paired errors whose population medians have a known ratio (0.9), over 300 repeated
    experiments of 100 trials the 95% interval covers it at least as often as 95% allows (3
    standard errors of the coverage; percentile intervals of medians are somewhat conservative), and
    it is not much wider than the spread the ratio really has across experiments (resampling the
    two methods independently, not in pairs, gives 6x that width here)."""
    import numpy as np

    mod = load_example()
    rng = np.random.default_rng(5)
    b = rng.lognormal(size=(100, 3))
    lo, hi = mod.paired_ratio_interval(0.8 * b, b, rng)
    assert abs(lo - 0.8) < 1e-12 and abs(hi - 0.8) < 1e-12
    covered, widths, ratios = 0, [], []
    for _ in range(300):
        b = rng.lognormal(size=(100, 1))
        a = 0.9 * b * np.exp(0.05 * rng.standard_normal(b.shape))  # median of a: 0.9 times b's
        lo, hi = mod.paired_ratio_interval(a, b, rng, resamples=1000)
        covered += lo <= 0.9 <= hi
        widths.append(hi - lo)
        ratios.append(np.median(a) / np.median(b))
    assert covered / 300 >= 0.95 - 3 * np.sqrt(0.95 * 0.05 / 300)
    assert np.median(widths) < 1.5 * (2 * 1.96 * np.std(ratios))


def test_relief_axis_adds_the_relief_method_and_rough_planes_cost_the_homographies():
    """--relief R: every plane gets relief R sigma; the separate H (which models no relief) is worse
    on rough planes than on flat ones of the same seeds, and the relief rows are there."""
    mod = load_example()
    rough = {(r["n_planes"], r["sigma"], r["method"]): r for r in mod.run(2, 0, progress=False, relief=2.0)}
    flat = {(r["n_planes"], r["sigma"], r["method"]): r for r in mod.run(2, 0, progress=False)}
    assert {k[2] for k in rough} == {"joint", "separate", "linear", "relief"}
    assert {k[2] for k in flat} == {"joint", "separate", "linear"}
    worse = [rough[(n, s, "separate")]["H_median"] > flat[(n, s, "separate")]["H_median"]
             for n in mod.N_PLANES for s in mod.SIGMAS]
    assert sum(worse) >= 0.9 * len(worse)
