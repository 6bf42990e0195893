import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pytest

import fhgraph
from fhgraph.cli import CLIError, build_parser, main, read_matches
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
    labels = np.array(d["labels"])
    # no planes; every match correct, so at most the chance share beyond the 99% epipolar bound is -2
    assert d["H"] == {} and set(labels) <= {-1, -2} and np.mean(labels == -2) <= 0.02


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
    assert "expected a positive number of pixels or 'estimate', got 'half'" in capsys.readouterr().err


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


@pytest.mark.parametrize("x2_shape, lab_shape, message", [
    ((60, 3), None, r"array 'x2': expected shape \(N, 2\), pixel coordinates, got \(60, 3\)"),
    ((59, 2), None, "arrays 'x1' and 'x2': 60 and 59 rows"),
    ((60, 2), (59,), r"array 'label': expected shape \(60,\), one label per match, got \(59,\)"),
])
def test_npz_shapes_are_checked(tmp_path, x2_shape, lab_shape, message):
    """The reader's NPZ arrays: x1, x2 (N, 2) with the same N, labels (N,) (fuzz finding: an x2 of
    3 columns used to be returned as it was)."""
    rng = np.random.default_rng(0)
    arrays = {"x1": rng.normal(size=(60, 2)), "x2": rng.normal(size=x2_shape)}
    if lab_shape:
        arrays["label"] = np.zeros(lab_shape, int)
    np.savez(tmp_path / "m.npz", **arrays)
    with pytest.raises(CLIError, match=message):
        read_matches(tmp_path / "m.npz", "label" if lab_shape else None)
    np.savez(tmp_path / "e.npz", x1=np.zeros((0, 2)), x2=np.zeros((0, 2)))
    with pytest.raises(CLIError, match="no matches"):
        read_matches(tmp_path / "e.npz")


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


# ------------------------------------------------------------------ user errors: one line, exit code 2


def fails(capsys, argv, *fragments):
    """main(argv) exits with code 2 and a one-line 'fhgraph <command>: error: ...' naming the problem."""
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse
        rc = exc.code
    cap = capsys.readouterr()
    assert rc == 2, cap.err
    assert "Traceback" not in cap.err
    last = cap.err.strip().splitlines()[-1]
    assert last.startswith(f"fhgraph {argv[0]}: error: "), cap.err
    for f in fragments:
        assert f in last, last
    return cap


def test_csv_not_utf8_names_the_file_and_line(tmp_path, scene, capsys):
    write_csv(tmp_path / "m.csv", scene)
    lines = (tmp_path / "m.csv").read_bytes().split(b"\n")
    lines[2] = "1,2,3,caf\xe9,0".encode("latin-1")  # line 3, in Latin-1
    (tmp_path / "m.csv").write_bytes(b"\n".join(lines))
    fails(capsys, ["estimate", str(tmp_path / "m.csv"), "--json", str(tmp_path / "r.json")],
          "m.csv: line 3: not UTF-8 text (byte 0xe9)")


def test_csv_with_a_utf8_bom_is_read(tmp_path, scene):
    write_csv(tmp_path / "m.csv", scene)
    (tmp_path / "m.csv").write_bytes(b"\xef\xbb\xbf" + (tmp_path / "m.csv").read_bytes())
    out = tmp_path / "r.json"
    assert main(["estimate", str(tmp_path / "m.csv"), "--labels", "plane", "--sigma", "0.5", "--json", str(out)]) == 0
    assert set(json.loads(out.read_text())["H"]) == {"0", "1"}


def test_corrupt_npz(tmp_path, scene, capsys):
    np.savez(tmp_path / "good.npz", x1=scene.x1, x2=scene.x2)
    good = (tmp_path / "good.npz").read_bytes()
    cases = {
        "text.npz": (b"x1,y1,x2,y2\n1,2,3,4\n", "not an NPZ archive"),
        "garbage.npz": (b"PK\x03\x04" + b"\x00" * 60, "cannot read the NPZ archive"),
        "truncated.npz": (good[:len(good) // 2], "cannot read the NPZ archive"),
        "flipped.npz": (good[:200] + bytes([good[200] ^ 0xFF]) + good[201:], "cannot read the NPZ archive"),
    }
    for name, (data, message) in cases.items():
        (tmp_path / name).write_bytes(data)
        fails(capsys, ["estimate", str(tmp_path / name), "--json", str(tmp_path / "r.json")], f"{name}: {message}")
    np.save(tmp_path / "single.npy", scene.x1)
    (tmp_path / "single.npy").rename(tmp_path / "single.npz")
    fails(capsys, ["estimate", str(tmp_path / "single.npz"), "--json", str(tmp_path / "r.json")],
          "single.npz: a single .npy array, not an NPZ archive")


def test_matches_that_is_a_directory(tmp_path, capsys):
    fails(capsys, ["estimate", str(tmp_path), "--json", str(tmp_path / "r.json")], f"{tmp_path}: is a directory")
    fails(capsys, ["estimate", str(tmp_path / "none.csv"), "--json", str(tmp_path / "r.json")], "none.csv: no such file")


def test_json_not_writable_is_found_before_the_estimate(tmp_path, scene, capsys):
    write_csv(tmp_path / "m.csv", scene)
    (tmp_path / "out").mkdir()
    cap = fails(capsys, ["estimate", str(tmp_path / "m.csv"), "--json", str(tmp_path / "out")],
                f"--json: {tmp_path / 'out'} is a directory")
    assert cap.out == ""  # the estimate did not run
    cap = fails(capsys, ["estimate", str(tmp_path / "m.csv"), "--json", str(tmp_path / "m.csv" / "sub" / "r.json")],
                f"--json: cannot create {tmp_path / 'm.csv' / 'sub' / 'r.json'}: {tmp_path / 'm.csv'} is not a directory")
    assert cap.out == ""
    out = tmp_path / "new" / "dir" / "r.json"  # missing folders are still created
    assert main(["estimate", str(tmp_path / "m.csv"), "--labels", "plane", "--json", str(out)]) == 0
    assert out.is_file() and sorted(p.name for p in (tmp_path / "new" / "dir").iterdir()) == ["r.json"]


def write_vgg(directory, cameras=True, p3d=True, n=10):
    """Two views of n 3D points (too few for the evaluation's 20 shared tracks)."""
    directory.mkdir(parents=True, exist_ok=True)
    X = np.random.default_rng(0).uniform(-1, 1, (n, 3)) + [0, 0, 5]
    for k in range(2):
        P = np.array([[500.0, 0, 320, 500 * k], [0, 500, 240, 0], [0, 0, 1, 0]])
        x = (P @ np.c_[X, np.ones(n)].T).T
        np.savetxt(directory / f"t.00{k}.corners", x[:, :2] / x[:, 2:])
        if cameras:
            np.savetxt(directory / f"t.00{k}.P", P)
    (directory / "t.nview-corners").write_text("".join(f"{i} {i}\n" for i in range(n)))
    if p3d:
        np.savetxt(directory / "t.p3d", X)
    return directory


def test_sequence_data_errors(tmp_path, capsys):
    (tmp_path / "f.txt").write_text("x")
    fails(capsys, ["sequence", str(tmp_path / "f.txt")], "f.txt is not a directory")
    d = write_vgg(tmp_path / "nop3d", p3d=False)
    fails(capsys, ["sequence", str(d), "--image-size", "640", "480", "--pair", "0", "1"],
          "--planes 3d needs the 3D points", "p3d")
    d = write_vgg(tmp_path / "noP", cameras=False)
    fails(capsys, ["sequence", str(d), "--image-size", "640", "480", "--pair", "0", "1"],
          "no cameras", ".P files")
    d = write_vgg(tmp_path / "tiny")
    fails(capsys, ["sequence", str(d), "--image-size", "640", "480", "--pair", "0", "1", "--linked", "--no-progress"],
          "--linked: no pair of views shares at least 20 tracks")


@pytest.mark.parametrize("argv,message", [
    (["--image-size", "0", "0"], "argument --image-size: expected a positive integer, got '0'"),
    (["--image-size", "640", "-1"], "argument --image-size: expected a positive integer, got '-1'"),
    (["--samples", "0"], "argument --samples: expected a positive integer, got '0'"),
    (["--sigma", "-1"], "argument --sigma: expected a positive finite number, got '-1'"),
    (["--sigma", "nan"], "argument --sigma: expected a positive finite number, got 'nan'"),
    (["--plane-threshold", "-1"], "argument --plane-threshold: expected a positive finite number, got '-1'"),
    (["--plane-threshold", "0"], "argument --plane-threshold: expected a positive finite number, got '0'"),
    (["--planes", "2d", "--detect-sigma", "-1"],
     "argument --detect-sigma: expected a positive number of pixels or 'estimate', got '-1'"),
])
def test_sequence_bad_numbers_are_parse_errors(tmp_path, capsys, argv, message):
    d = write_vgg(tmp_path / "tiny")
    fails(capsys, ["sequence", str(d), "--pair", "0", "1", "--no-progress", *(["--image-size", "640", "480"]
          if "--image-size" not in argv else []), *argv], message)


@pytest.mark.parametrize("argv,message", [
    (["demo", "--planes", "0"], "argument --planes: expected a positive integer, got '0'"),
    (["demo", "--sigma", "0"], "argument --sigma: expected a positive finite number, got '0'"),
    (["demo", "--seed", "-1"], "argument --seed: expected a non-negative integer, got '-1'"),
    (["estimate", "m.csv", "--json", "r.json", "--seed", "-1"],
     "argument --seed: expected a non-negative integer, got '-1'"),
    (["estimate", "m.csv", "--json", "r.json", "--sigma", "-1"],
     "argument --sigma: expected a positive number of pixels or 'estimate', got '-1'"),
])
def test_other_bad_numbers_are_parse_errors(capsys, argv, message):
    fails(capsys, argv, message)


def test_plot_without_matplotlib_fails_before_the_evaluation(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib raises ImportError
    cap = fails(capsys, ["corridor", "--plot", str(tmp_path / "pics"), "--samples", "100", "--no-progress"],
                "--plot: needs matplotlib (pip install 'fhgraph[plot]')")
    assert cap.out == "" and not (tmp_path / "pics").exists()


def test_plot_and_json_outputs_are_checked_before_the_evaluation(tmp_path, capsys):
    (tmp_path / "f").write_text("x")
    cap = fails(capsys, ["corridor", "--plot", str(tmp_path / "f"), "--no-progress"],
                f"--plot: {tmp_path / 'f'} is not a directory")
    assert cap.out == ""
    cap = fails(capsys, ["corridor", "--json", str(tmp_path), "--no-progress"], f"--json: {tmp_path} is a directory")
    assert cap.out == ""


def test_every_option_has_a_help_text():
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    missing = [f"{name} {a.dest}" for name, p in sub.choices.items() for a in p._actions
               if not isinstance(a, argparse._HelpAction) and not a.help]
    assert missing == []


# -- fhgraph images ---------------------------------------------------------------------------------

def test_images_on_bundled_corridor_frames(tmp_path, capsys):
    from fhgraph.datasets import corridor

    seq = corridor()
    out, pic = tmp_path / "r.json", tmp_path / "pic.png"
    assert main(["images", str(seq.image_paths[0]), str(seq.image_paths[4]), "--json", str(out),
                 "--plot", str(pic)]) == 0
    text = capsys.readouterr().out
    d = json.loads(out.read_text())
    n = len(d["labels"])
    assert f"SIFT matches (ratio < 0.8, mutual nearest neighbours): {n}" in text
    assert f"{n} matches" in text and f"outliers {d['outliers']}" in text
    assert np.array(d["F"]).shape == (3, 3) and len(d["H"]) >= 2
    assert len(d["matches"]["x1"]) == n and d["outliers"] == n - sum(d["inliers"])
    # the schema of fhgraph estimate --json, plus the matches
    sc = simulate(2, sigma=0.5, points_per_plane=40, off_plane_points=40, rng=3)
    write_csv(tmp_path / "m.csv", sc, labels=False)
    assert main(["estimate", str(tmp_path / "m.csv"), "--json", str(tmp_path / "e.json")]) == 0
    assert set(json.loads((tmp_path / "e.json").read_text())) | {"matches"} == set(d)
    assert pic.is_file() and pic.stat().st_size > 10_000


def test_images_max_size_gives_matches_in_full_resolution_pixels(tmp_path, capsys):
    """--max-size: photos larger than it are shrunk for the features; the matches (JSON) stay in the
    photos' own pixels, and the summary and JSON say what was done."""
    import cv2

    from fhgraph.datasets import corridor

    seq = corridor()
    paths = []
    for i in (0, 4):  # 1024 x 1024 copies of the 512 x 512 frames
        img = cv2.imread(str(seq.image_paths[i]), cv2.IMREAD_GRAYSCALE)
        paths.append(tmp_path / f"big{i}.png")
        cv2.imwrite(str(paths[-1]), cv2.resize(img, (1024, 1024), interpolation=cv2.INTER_CUBIC))
    out = tmp_path / "r.json"
    assert main(["images", *map(str, paths), "--max-size", "512", "--json", str(out)]) == 0
    assert "features on photos shrunk to at most 512 px" in capsys.readouterr().out
    d = json.loads(out.read_text())
    x1 = np.array(d["matches"]["x1"])
    assert d["matches"]["max_size"] == 512 and x1.max() > 600  # full-resolution pixels
    ref = fhgraph.match(*seq.image_paths[:5:4])  # the same content at 512 px: matches at half the coordinates
    assert abs(len(x1) - len(ref.x1)) < 0.25 * len(ref.x1)
    with pytest.raises(SystemExit):
        main(["images", *map(str, paths), "--max-size", "10"])


def test_python_dash_m_runs_the_command_line():
    import subprocess

    out = subprocess.run([sys.executable, "-m", "fhgraph", "images", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "--max-size" in out.stdout


def test_images_errors_are_one_line(tmp_path, capsys):
    from fhgraph.datasets import corridor

    seq = corridor()
    assert main(["images", str(tmp_path / "nope.png"), str(seq.image_paths[4])]) == 2
    assert "nope.png" in capsys.readouterr().err
    blank = tmp_path / "blank.png"
    import cv2

    cv2.imwrite(str(blank), np.zeros((64, 64), np.uint8))
    assert main(["images", str(blank), str(seq.image_paths[4])]) == 2
    assert "only 0 matches" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["images", str(blank), str(blank), "--ratio", "1.5"])


def test_estimate_prints_the_summary_without_json(tmp_path, capsys, scene):
    write_csv(tmp_path / "m.csv", scene)
    assert main(["estimate", str(tmp_path / "m.csv"), "--labels", "plane", "--sigma", "0.5"]) == 0
    text = capsys.readouterr().out
    assert "TwoViewResult: method joint" in text and "plane 0: 40 points, plane 1: 40" in text
    assert main(["estimate", str(tmp_path / "m.csv"), "--covariance"]) == 2
    assert "--covariance" in capsys.readouterr().err


def test_sequence_of_three_views_runs_with_its_defaults(tmp_path, capsys):
    """A sequence with fewer than 5 views: the default Table II pair is its first estimated pair."""
    import shutil

    from fhgraph import datasets

    src = Path(datasets.__file__).parent / "data" / "corridor"
    d = tmp_path / "three"
    d.mkdir()
    for k in range(3):
        for ext in ("P", "corners"):
            shutil.copy(src / f"bt.00{k}.{ext}", d / f"bt.00{k}.{ext}")
        shutil.copy(src / "images" / f"bt.00{k}.png", d / f"bt.00{k}.png")
    tracks = [line.split()[:3] for line in (src / "bt.nview-corners").read_text().splitlines()]
    keep = [i for i, t in enumerate(tracks) if sum(c != "*" for c in t) >= 2]
    (d / "bt.nview-corners").write_text("".join(" ".join(tracks[i]) + "\n" for i in keep))
    X = np.loadtxt(src / "bt.p3d")
    np.savetxt(d / "bt.p3d", X[keep])
    assert main(["sequence", str(d), "--samples", "500", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "Table II - views 0-1" in out and "CALI-SIMU" in out


def test_images_with_intrinsics_prints_the_pose_and_the_normals(tmp_path, capsys):
    """--K: the calibrated estimate; the printed pose is the result's (R as axis-angle, t, n_k), and
    its rotation is within a degree of the Corridor cameras' relative rotation."""
    from fhgraph.datasets import corridor
    from fhgraph.geometry import essential as ess
    seq = corridor()
    kfile, k2file = tmp_path / "K.txt", tmp_path / "K2.txt"  # the two cameras' own intrinsics (RQ of P)
    np.savetxt(kfile, ess.intrinsics_from_camera(seq.P[0], seq.points3d)[0])
    np.savetxt(k2file, ess.intrinsics_from_camera(seq.P[4], seq.points3d)[0])
    assert main(["images", str(seq.image_paths[0]), str(seq.image_paths[4]), "--K", str(kfile),
                 "--K2", str(k2file)]) == 0
    text = capsys.readouterr().out
    line = next(s for s in text.splitlines() if s.strip().startswith("R:"))
    angle = float(line.split()[1])
    Rt, _, _ = ess.relative_pose(seq.P[0], seq.P[4], seq.points3d)
    assert abs(angle - ess.rotation_angle_deg(Rt, np.eye(3))) < 0.3  # 3.76 deg
    assert "t: (" in text and "n[" in text and "+-" in text
    bad = tmp_path / "bad.txt"
    bad.write_text("1 0 0\n0 1 0\n")
    fails(capsys, ["images", str(seq.image_paths[0]), str(seq.image_paths[4]), "--K", str(bad)],
          "--K: expected a 3x3 matrix")
    fails(capsys, ["images", str(seq.image_paths[0]), str(seq.image_paths[4]), "--K2", str(kfile)],
          "--K2: needs --K")
    # cv2.decomposeProjectionMatrix's K of these cameras has a negative diagonal: refused, before matching
    flipped = tmp_path / "flipped.txt"
    np.savetxt(flipped, ess.intrinsics_from_camera(seq.P[0], seq.points3d)[0] @ np.diag([-1.0, -1.0, 1.0]))
    try:
        rc = main(["images", str(seq.image_paths[0]), str(seq.image_paths[4]), "--K", str(flipped)])
    except SystemExit as exc:
        rc = exc.code
    cap = capsys.readouterr()
    assert rc == 2 and "--K " in cap.err and "expected positive focal lengths" in cap.err
    assert "matches" not in cap.out  # the intrinsics are read before the photos are matched


def test_estimate_takes_relief(tmp_path, capsys):
    from fhgraph.simulate import simulate

    sc = simulate(2, sigma=0.5, points_per_plane=40, relief=1.5, rng=3)
    path = tmp_path / "m.csv"
    np.savetxt(path, np.column_stack([sc.x1, sc.x2, sc.labels]), delimiter=",", header="x1,y1,x2,y2,plane",
               comments="")
    out = tmp_path / "r.json"
    assert main(["estimate", str(path), "--labels", "plane", "--relief", "estimate", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    want = fhgraph.estimate(sc.x1, sc.x2, sc.labels, relief="estimate").relief
    assert {int(k): v for k, v in doc["relief"].items()} == pytest.approx(want) and any(v > 0 for v in want.values())
    fails(capsys, ["estimate", str(path), "--labels", "plane", "--relief", "-1"],
          "argument --relief: expected a number of pixels >= 0 or 'estimate'")


def test_damaged_npz_is_a_cli_error_and_leaves_no_file_open(tmp_path):
    """numpy's np.load(path) left its file open when the zip archive was damaged (a ResourceWarning per file,
    found by benchmarks/fuzz_estimate.py)."""
    import gc
    import warnings

    p = tmp_path / "m.npz"
    rng = np.random.default_rng(0)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        for _ in range(5):
            p.write_bytes(b"PK\x03\x04" + rng.bytes(int(rng.integers(10, 300))))
            with pytest.raises(CLIError, match="cannot read the NPZ archive"):
                read_matches(p)
            gc.collect()
    assert not [w for w in seen if issubclass(w.category, ResourceWarning)]


def test_a_closed_stdout_ends_the_command_quietly():
    """``fhgraph demo | head -1``: the reader goes away before the output is written; no traceback,
    exit status 141 (128 + SIGPIPE, as for a process the signal kills)."""
    import subprocess

    p = subprocess.Popen([sys.executable, "-m", "fhgraph", "demo"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()  # before the child has imported anything: its first write or flush meets a closed pipe
    err = p.stderr.read().decode()
    p.stderr.close()
    assert p.wait(timeout=120) == 141
    assert "Traceback" not in err and "BrokenPipeError" not in err
