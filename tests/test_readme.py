"""The README's API tour runs as written, and what its comments say holds (STYLE: docs that drift
from the code are a defect)."""

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def test_api_tour_runs_and_its_comments_hold():
    text = README.read_text()
    tour = text[text.index("## API tour"):]
    code = re.search(r"```python\n(.*?)```", tour, re.S).group(1)
    ns = {}
    exec(compile(code, "README API tour", "exec"), ns)
    r, scene = ns["r"], ns["scene"]
    fhgraph = ns["fhgraph"]
    assert fhgraph.metrics.compatibility(r.H[0], r.F) < 1e-12  # "~1e-15"
    assert np.linalg.matrix_rank(r.covariance_F(), tol=1e-10 * np.abs(r.covariance_F()).max()) == 7
    assert np.linalg.matrix_rank(r.covariance_H(0), tol=1e-10 * np.abs(r.covariance_H(0)).max()) == 8
    assert r.covariance_e2().shape == (2, 2) and r.covariance_transfer(0, scene.x1[:5]).shape == (5, 2, 2)
    assert ns["sep"].method == "separate" and ns["lin"].method == "linear" and r.method == "joint"
    assert abs(np.linalg.norm(r.F) - 1) < 1e-12 and abs(np.linalg.norm(r.e2) - 1) < 1e-12
