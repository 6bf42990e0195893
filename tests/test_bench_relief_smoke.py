"""benchmarks/bench_relief.py runs end to end (--quick) and writes its tables."""

import importlib.util
import json
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_relief.py"


def test_quick_run_writes_every_section(tmp_path):
    spec = importlib.util.spec_from_file_location("bench_relief", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    res = mod.main(["--quick", "--out", str(tmp_path)])
    doc = json.loads((tmp_path / "relief.json").read_text())
    assert len(doc["simulation"]) == len(mod.N_PLANES) * len(mod.TAUS)
    assert set(doc["covariance"]) == {"tau=0 sigma", "tau=1 sigma", "tau=2 sigma", "tau=2 sigma, given"}
    md = (tmp_path / "relief.md").read_text()
    for heading in ("## 1. Simulation", "## 2. Covariance", "## 4. Speed"):
        assert heading in md
    flat = [r for r in res["simulation"] if r["tau"] == 0]
    assert all(0 <= r["flat_kept"] <= 1 for r in flat) and all(r["F_median"]["SIMU"] > 0 for r in flat)
