import json

import numpy as np
import pytest

from fhgraph.cli import main
from fhgraph.simulate import simulate


@pytest.fixture
def scene():
    return simulate(2, sigma=0.5, points_per_plane=40, off_plane_points=40, rng=3)


def write_csv(path, sc, labels=True, extra=None):
    lines = ["x1,y1,x2,y2" + (",plane" if labels else "")]
    for a, b, k in zip(sc.x1, sc.x2, sc.labels):
        lines.append(f"{a[0]},{a[1]},{b[0]},{b[1]}" + (f",{k}" if labels else ""))
    if extra:
        lines.append(extra)
    path.write_text("\n".join(lines) + "\n")


def test_estimate_from_csv_with_labels_and_covariance(tmp_path, scene):
    write_csv(tmp_path / "m.csv", scene)
    out = tmp_path / "r.json"
    assert main(["estimate", str(tmp_path / "m.csv"), "--labels", "plane", "--covariance", "--sigma", "0.5",
                 "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert set(d["H"]) == {"0", "1"} and np.array(d["covariance_F"]).shape == (9, 9)
    assert d["status"] == "converged"


def test_estimate_from_npz_without_planes(tmp_path, scene):
    np.savez(tmp_path / "m.npz", x1=scene.x1, x2=scene.x2)
    out = tmp_path / "r.json"
    assert main(["estimate", str(tmp_path / "m.npz"), "--no-planes", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["H"] == {} and set(d["labels"]) == {-1}


def test_estimate_detects_planes_without_labels(tmp_path, scene):
    write_csv(tmp_path / "m.csv", scene, labels=False)
    out = tmp_path / "r.json"
    assert main(["estimate", str(tmp_path / "m.csv"), "--sigma", "0.5", "--json", str(out)]) == 0
    assert len(json.loads(out.read_text())["H"]) == 2
    out2 = tmp_path / "r2.json"
    assert main(["estimate", str(tmp_path / "m.csv"), "--sigma", "0.5", "--seed", "0", "--json", str(out2)]) == 0
    assert json.loads(out2.read_text())["labels"] == json.loads(out.read_text())["labels"]  # the default seed is 0


def test_estimate_with_sigma_estimate_and_a_bad_sigma(tmp_path, scene, capsys):
    write_csv(tmp_path / "m.csv", scene, labels=False)
    out = tmp_path / "r.json"
    assert main(["estimate", str(tmp_path / "m.csv"), "--sigma", "estimate", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["sigma"] == pytest.approx(0.5, rel=0.25) and len(d["H"]) == 2
    with pytest.raises(SystemExit):
        main(["estimate", str(tmp_path / "m.csv"), "--sigma", "half", "--json", str(out)])
    assert "expected a number of pixels or 'estimate', got 'half'" in capsys.readouterr().err


@pytest.mark.parametrize("extra,message", [
    ("1,2,3,abc,0", "line 122: column 'y2': expected a number, got 'abc'"),
    ("1,2,nan,4,0", "line 122: column 'x2': NaN or inf"),
])
def test_csv_errors_name_the_line(tmp_path, scene, capsys, extra, message):
    write_csv(tmp_path / "m.csv", scene, extra=extra)
    assert main(["estimate", str(tmp_path / "m.csv"), "--labels", "plane", "--json", str(tmp_path / "r.json")]) == 2
    assert message in capsys.readouterr().err


def test_missing_columns_and_arrays(tmp_path, capsys, scene):
    (tmp_path / "m.csv").write_text("a,b,c,d\n1,2,3,4\n")
    assert main(["estimate", str(tmp_path / "m.csv"), "--json", str(tmp_path / "r.json")]) == 2
    assert "line 1: missing column(s) ['x1', 'y1', 'x2', 'y2']" in capsys.readouterr().err
    np.savez(tmp_path / "m.npz", x1=scene.x1)
    assert main(["estimate", str(tmp_path / "m.npz"), "--json", str(tmp_path / "r.json")]) == 2
    assert "array 'x2' is missing" in capsys.readouterr().err
    x1 = scene.x1.copy()
    x1[0, 0] = np.inf
    np.savez(tmp_path / "m.npz", x1=x1, x2=scene.x2)
    assert main(["estimate", str(tmp_path / "m.npz"), "--json", str(tmp_path / "r.json")]) == 2
    assert "array 'x1' has NaN or inf" in capsys.readouterr().err


def test_demo_runs(capsys):
    assert main(["demo", "--planes", "2"]) == 0
    assert "joint" in capsys.readouterr().out
