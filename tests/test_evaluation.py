import json

import numpy as np
import pytest

from fhgraph.cli import main
from fhgraph.datasets import corridor, load_vgg
from fhgraph.evaluation import PAPER, EvaluationOptions, evaluate_sequence, format_tables
from fhgraph.geometry import project
from fhgraph.simulate import simulate


@pytest.fixture(scope="module")
def corridor_doc():
    return evaluate_sequence(corridor(), pairs=[(3, 4), (0, 1), (2, 6)], options={"samples": 5000},
                             progress=False)


def test_corridor_pairs_layout_and_order_of_methods(corridor_doc):
    doc = json.loads(json.dumps(corridor_doc))  # JSON-ready
    assert doc["dataset"] == "bt" and doc["image_size"] == [512, 512] and len(doc["view_names"]) == 11
    rec = doc["pairs"][0]
    assert rec["views"] == [3, 4] and rec["points"] == 350 == len(rec["tracks"]) == len(rec["labels"])
    assert set(rec["F"]) == {"CALI", "SIMU", "LM", "NORM", "RELIEF"} and set(rec["H"]) == {"SIMU", "LM", "NORM", "RELIEF"}
    assert sum(rec["plane_points"].values()) == sum(1 for v in rec["labels"] if v >= 0)
    for r in doc["pairs"]:
        assert set(r["h_error"]["SIMU"]) == set(r["plane_points"])
    # the pair of Table II: joint closer to CALI than NORM
    assert rec["distance"]["SIMU"] < rec["distance"]["NORM"]
    s = doc["summary"]
    assert s["distance"]["SIMU"]["n"] == 3
    assert s["h_error"]["SIMU"]["median"] < s["h_error"]["LM"]["median"]


def test_tables_show_the_paper_numbers(corridor_doc):
    text = format_tables(corridor_doc, pair=(3, 4))
    for v in (PAPER["table2"]["CALI-SIMU"], PAPER["table3"]["CALI-LM"][0], PAPER["table3_epipole"]["NORM"][1]):
        assert f"{v:.4f}" in text
    assert "Table H" in text


def write_vgg(directory, prefix=None, start=1, images=False, views=3):
    """A VGG-format sequence from a synthetic scene: no prefix, numbering from `start`."""
    rng = np.random.default_rng(5)
    sc = simulate(2, sigma=0.0, points_per_plane=40, off_plane_points=40, rng=8)
    K = np.array([[1, 0, 256.0], [0, 1, 256.0], [0, 0, 1]])
    Ps = [K @ sc.P1, K @ sc.P2, K @ (sc.P1 + 0.3 * (sc.P2 - sc.P1))][:views]
    directory.mkdir(parents=True, exist_ok=True)
    stem = (prefix + ".") if prefix else ""
    n = len(sc.X)
    nview = np.zeros((n, views), dtype=object)
    for v, P in enumerate(Ps):
        x = project(P, sc.X) + 0.3 * rng.standard_normal((n, 2))
        order = rng.permutation(n)
        seen = rng.random(n) > 0.05
        rows = []
        for t in order:
            if seen[t]:
                nview[t, v] = len(rows)
                rows.append(x[t])
            else:
                nview[t, v] = "*"
        name = f"{stem}{start + v:03d}"
        np.savetxt(directory / f"{name}.corners", np.array(rows), fmt="%.4f")
        np.savetxt(directory / f"{name}.P", P, fmt="%.10g")
        if images:
            import cv2

            cv2.imwrite(str(directory / f"{name}.png"), np.zeros((512, 512), np.uint8))
    (directory / f"{stem}nview-corners").write_text("\n".join(" ".join(str(c) for c in row) for row in nview) + "\n")
    np.savetxt(directory / f"{stem}p3d", sc.X, fmt="%.10g")
    return sc


def test_sequence_command_on_other_naming_forms(tmp_path, capsys):
    d = tmp_path / "seq"
    write_vgg(d, prefix=None, start=1)
    out = tmp_path / "out.json"
    assert main(["sequence", str(d), "--image-size", "512", "512", "--pair", "0", "1", "--samples", "2000",
                 "--planes", "3d", "--json", str(out), "--no-progress"]) == 0
    doc = json.loads(out.read_text())
    assert [r["views"] for r in doc["pairs"]] == [[0, 1], [0, 2], [1, 2]]
    assert doc["view_names"] == ["001", "002", "003"]
    assert "Table III" in capsys.readouterr().out
    # the planes found in 3D are the two true planes
    assert len(doc["pairs"][0]["plane_points"]) == 2
    assert doc["pairs"][0]["distance"]["SIMU"] < 0.5  # the wide-baseline pair, 0.3 px corner noise
    assert all(np.isfinite(list(r["distance"].values())).all() for r in doc["pairs"])


def test_sequence_without_images_needs_image_size(tmp_path, capsys):
    d = tmp_path / "seq"
    write_vgg(d, prefix="abc", start=0)
    assert main(["sequence", str(d), "--no-progress"]) == 2
    assert "--image-size" in capsys.readouterr().err


def test_sequence_with_images_and_2d_planes(tmp_path):
    d = tmp_path / "seq"
    write_vgg(d, prefix="abc", start=0, images=True, views=2)
    seq = load_vgg(d)
    assert seq.image_size == (512, 512)
    doc = evaluate_sequence(seq, planes="2d", options=EvaluationOptions(samples=2000), progress=False)
    assert len(doc["pairs"]) == 1 and doc["pairs"][0]["plane_points"]


def test_pairs_with_few_points_are_skipped(tmp_path):
    doc = evaluate_sequence(corridor(), pairs=[(0, 10), (3, 4)], options={"samples": 1000, "min_points": 200},
                            progress=False)
    assert doc["skipped"] == [[0, 10, 104]]
    assert "skipped" in format_tables(doc)


def test_corridor_command_writes_json_and_plots(tmp_path, monkeypatch, capsys):
    import fhgraph.evaluation as ev

    real = ev.evaluate_sequence

    def few(seq, **kw):  # keep the test fast: three pairs
        return real(seq, pairs=[(3, 4), (4, 5), (0, 2)], **kw)

    monkeypatch.setattr(ev, "evaluate_sequence", few)
    assert main(["corridor", "--samples", "2000", "--json", str(tmp_path / "c.json"), "--plot", str(tmp_path / "p"),
                 "--no-progress"]) == 0
    names = sorted(p.name for p in (tmp_path / "p").iterdir())
    assert names == ["distance_per_pair.png", "epipoles_3_4.png", "frame_3_4.png"]
    assert "[0.7270]" in capsys.readouterr().out


def test_corridor_example_main(monkeypatch, capsys):
    import importlib.util
    from pathlib import Path

    import fhgraph.evaluation as ev

    real = ev.evaluate_sequence
    monkeypatch.setattr(ev, "evaluate_sequence", lambda seq, **kw: real(seq, pairs=[(3, 4)], **kw))
    path = Path(__file__).resolve().parents[1] / "examples" / "corridor.py"
    spec = importlib.util.spec_from_file_location("corridor_example", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--samples", "1000", "--no-progress"]) == 0
    assert "Table II" in capsys.readouterr().out


def test_2d_detection_at_the_estimated_noise_level(capsys):
    """--planes 2d --detect-sigma estimate: each pair's planes are detected at the noise level its
    matches show (well below the evaluation's 0.5 px on the Corridor), and verified at it."""
    pairs = [(3, 4), (1, 4)]
    a = evaluate_sequence(corridor(), planes="2d", pairs=pairs, progress=False,
                          options=EvaluationOptions(samples=2000, detect_sigma="estimate"))
    b = evaluate_sequence(corridor(), planes="2d", pairs=pairs, progress=False,
                          options=EvaluationOptions(samples=2000))
    for ra, rb in zip(a["pairs"], b["pairs"]):
        assert 0.05 < ra["detect_sigma"] < 0.4 and rb["detect_sigma"] == 0.5
        # a tighter noise level keeps fewer points on the planes
        assert sum(ra["plane_points"].values()) < sum(rb["plane_points"].values())
    for bad in (0.0, -1.0, "auto", True):
        with pytest.raises(ValueError, match="detect_sigma"):
            EvaluationOptions(detect_sigma=bad)


def test_3d_labels_verified_at_the_estimated_noise_level():
    """--planes 3d --detect-sigma estimate: the same 3D labels, verified at each pair's measured noise:
    a subset of the fixed 0.5 px verification's plane points."""
    pairs = [(3, 4), (1, 4)]
    a = evaluate_sequence(corridor(), pairs=pairs, progress=False,
                          options=EvaluationOptions(samples=2000, detect_sigma="estimate"))
    b = evaluate_sequence(corridor(), pairs=pairs, progress=False, options=EvaluationOptions(samples=2000))
    for ra, rb in zip(a["pairs"], b["pairs"]):
        assert 0.05 < ra["detect_sigma"] < 0.4 and rb["detect_sigma"] == 0.5
        la, lb = np.array(ra["labels"]), np.array(rb["labels"])
        assert np.all(lb[la >= 0] == la[la >= 0]) and (la >= 0).sum() < (lb >= 0).sum()
