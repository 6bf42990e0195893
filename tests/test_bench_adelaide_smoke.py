import importlib.util
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_adelaide.py"


def test_adelaide_benchmark_runs_on_one_scene(tmp_path):
    spec = importlib.util.spec_from_file_location("bench_adelaide", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.main(["--quick", "--scenes", "sene", "--runs", "1", "--out", str(tmp_path)])
    outs = sorted(p.name for p in tmp_path.iterdir())
    assert any(n.endswith(".md") for n in outs) and any(n.endswith(".json") for n in outs)
