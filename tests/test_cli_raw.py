"""The CLI on raw matches: --no-planes is a robust F; labels written as JSON (-2 = outlier) read back."""

import json

import numpy as np

import fhgraph

from fhgraph.cli import main
from fhgraph.metrics import epipolar_error
from fhgraph.simulate import simulate


def raw_csv(path, seed=0, wrong=60):
    sc = simulate(2, sigma=0.5, points_per_plane=40, off_plane_points=40, rng=seed)
    rng = np.random.default_rng(seed)
    x1 = np.vstack([sc.x1, rng.uniform(-256, 256, (wrong, 2))])
    x2 = np.vstack([sc.x2, rng.uniform(-256, 256, (wrong, 2))])
    path.write_text("x1,y1,x2,y2\n" + "".join(f"{a[0]},{a[1]},{b[0]},{b[1]}\n" for a, b in zip(x1, x2)))
    return sc, x1, x2


def test_no_planes_on_raw_matches_rejects_the_wrong_ones(tmp_path):
    sc, x1, x2 = raw_csv(tmp_path / "m.csv")
    out = tmp_path / "r.json"
    assert main(["estimate", str(tmp_path / "m.csv"), "--no-planes", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["H"] == {}
    labels = np.array(d["labels"])
    assert np.mean(labels[len(sc.x1):] == -2) > 0.9 and np.mean(labels[:len(sc.x1)] == -1) > 0.95
    F = np.array(d["F"])
    assert epipolar_error(F, sc.x1_true, sc.x2_true) < 0.5  # every match used, the error was ~100 px


def test_labels_of_a_raw_estimate_read_back_from_csv(tmp_path):
    sc, x1, x2 = raw_csv(tmp_path / "m.csv", seed=1)
    out = tmp_path / "r.json"
    assert main(["estimate", str(tmp_path / "m.csv"), "--json", str(out)]) == 0
    labels = np.array(json.loads(out.read_text())["labels"])
    assert (labels == -2).sum() > 50
    lines = (tmp_path / "m.csv").read_text().splitlines()
    (tmp_path / "l.csv").write_text("\n".join([lines[0] + ",plane"] + [f"{a},{k}" for a, k in zip(lines[1:], labels)]))
    out2 = tmp_path / "r2.json"
    assert main(["estimate", str(tmp_path / "l.csv"), "--labels", "plane", "--json", str(out2)]) == 0
    d = json.loads(out2.read_text())
    keep = labels != -2
    np.testing.assert_array_equal(np.array(d["inliers"]), keep)
    alone = fhgraph.estimate(x1[keep], x2[keep], labels[keep])  # the outliers take no part
    np.testing.assert_allclose(np.array(d["F"]), alone.F, atol=1e-12)
