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
