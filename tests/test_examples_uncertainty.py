"""Smoke test of examples/uncertainty.py (epipole ellipse and epipolar bands, joint vs separate)."""

import importlib.util
import math
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "uncertainty.py"


def load_example():
    spec = importlib.util.spec_from_file_location("example_uncertainty", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_uncertainty_smoke(tmp_path, capsys):
    mod = load_example()
    tr = mod.main(["--out", str(tmp_path / "out"), "--seed", "0"])
    png = tmp_path / "out" / "uncertainty.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 10_000
    assert set(tr) == {"joint", "separate"}
    assert set(tr["joint"]) == {"F", "e2", "H[0]", "H[0] x", "H[1]", "H[1] x"} == set(tr["separate"])
    assert all(math.isfinite(v) and v > 0 for t in tr.values() for v in t.values())
    # the joint homographies borrow strength from all points: smaller predicted transfer covariance
    assert tr["joint"]["H[0] x"] < tr["separate"]["H[0] x"]
    assert tr["joint"]["H[1] x"] < tr["separate"]["H[1] x"]
    out = capsys.readouterr().out
    assert "seed 1: true epipole" in out and "Cov(e2) [px^2]" in out and str(png) in out
