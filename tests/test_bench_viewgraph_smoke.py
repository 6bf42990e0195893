"""Smoke test of benchmarks/bench_viewgraph.py: ``--smoke`` (tiny sizes, in-process) runs and writes its results."""

import importlib.util
import json
import math
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_viewgraph.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_viewgraph", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # its dataclasses look their module up there
    try:
        spec.loader.exec_module(mod)
        yield mod
    finally:
        sys.modules.pop(spec.name, None)


def test_smoke_run_writes_consistent_results(bench, tmp_path):
    res = bench.main(["--smoke", "--out", str(tmp_path)])
    for name in ("viewgraph.md", "viewgraph.json", "viewgraph_scaling.png"):
        assert (tmp_path / name).stat().st_size > 0
    saved = json.loads((tmp_path / "viewgraph.json").read_text())
    assert saved["meta"]["run"] == "smoke"

    cal = res["calibration"]
    assert set(bench.VARIANTS) <= set(cal["variants"])
    for name, v in cal["variants"].items():
        assert v["draws_ok"] == cal["draws"], name
        assert math.isfinite(v["trace_ratio_mean"]) and v["trace_ratio_mean"] > 0, name
        assert math.isfinite(v["nees_mean"]) and v["nees_mean"] > 0, name
    assert cal["variants"]["unlinked"]["links"] == {"homography": 0, "transfer": 0, "pose": 0}
    assert cal["variants"]["linked_none"]["links"]["homography"] > 0
    assert cal["verdict"]["closer_linked_weighting"] in ("none", "split", "track")

    rows = res["scaling"]["rows"]
    assert {(r["kind"], r["mode"]) for r in rows} == {(k, m) for k in ("all_pairs", "chain3") for m in bench.MODES}
    chain = [r for r in rows if r["kind"] == "chain3"]
    assert all(r["pairs"] == 3 * r["views"] - 6 for r in chain)
    assert all(r["links"]["homography"] > 0 for r in rows if r["mode"] == "linked")

    ov = res["overhead"]
    assert [r["factors"] for r in ov["trivial"]] == list(bench.SMOKE.overhead_factors)
    assert all(r["own_values_in_linearize"] == r["callbacks_in_linearize"] > 0 for r in ov["trivial"])

    many = res["many"]
    assert many["all_agree"] and len(many["rows"]) == 1 + len(bench.SMOKE.pool_sizes)
    assert "## 3. estimate_many" in (tmp_path / "viewgraph.md").read_text()


def test_render_rewrites_the_markdown_from_the_json(bench, tmp_path):
    bench.main(["--smoke", "--out", str(tmp_path), "--only", "many"])
    (tmp_path / "viewgraph.md").unlink()
    bench.main(["--render", str(tmp_path / "viewgraph.json")])
    assert "## 3. estimate_many" in (tmp_path / "viewgraph.md").read_text()


def test_worker_entry_point_prints_one_row(bench, capsys):
    bench.main(["--worker", "all_pairs", "3", "per_pair", "--reps", "1", "--no-tracemalloc"])
    row = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert row["pairs"] == 3 and row["mode"] == "per_pair" and row["tracemalloc_peak_mib"] is None


def test_conflicting_run_flags_are_rejected(bench):
    with pytest.raises(ValueError, match="--quick, --smoke: expected at most one of them"):
        bench.main(["--quick", "--smoke"])
