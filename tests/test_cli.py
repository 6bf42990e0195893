import json

import numpy as np
import pytest

import fhgraph
from fhgraph.cli import main
from fhgraph.metrics import compatibility, epipolar_error, transfer_error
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


def test_demo_rows_are_the_methods_they_name(capsys):
    # each row's numbers must be those of an estimate with the method the row names, on the scene
    # the demo draws; joint alone is compatible to machine precision (H_k^T F skew-symmetric)
    assert main(["demo", "--planes", "2", "--sigma", "0.7", "--seed", "4"]) == 0
    rows = {}
    for line in capsys.readouterr().out.splitlines():
        cells = line.split()
        if cells and cells[0] in ("joint", "separate", "linear"):
            rows[cells[0]] = [float(c) for c in cells[1:]]
    assert sorted(rows) == ["joint", "linear", "separate"]
    sc = simulate(2, sigma=0.7, rng=4)
    for method, (f_err, h_err, comp) in rows.items():
        r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=method, sigma=0.7)
        assert f_err == pytest.approx(epipolar_error(r.F, sc.x1_true, sc.x2_true), abs=6e-5)
        want_h = np.mean([transfer_error(r.H[k], sc.x1_true[sc.labels == k], sc.x2_true[sc.labels == k])
                          for k in r.H])
        assert h_err == pytest.approx(want_h, abs=6e-5)
        assert comp == pytest.approx(max(compatibility(H, r.F) for H in r.H.values()), rel=0.01)
    assert rows["joint"][2] < 1e-12
    assert rows["separate"][2] > 1e-6 and rows["linear"][2] > 1e-6
    assert rows["separate"][:2] != rows["linear"][:2]
