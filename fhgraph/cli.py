"""The ``fhgraph`` command line: ``corridor``, ``sequence``, ``estimate``, ``images`` and ``demo``."""

from __future__ import annotations

import argparse
import csv
import importlib
import io
import json
import math
import os
import sys
import tempfile
import zipfile
import zlib
from pathlib import Path

import numpy as np

__all__ = ["main", "read_matches"]


class CLIError(Exception):
    """A user error: printed without a traceback, exit code 2."""


def _check_output(path, option: str, directory: bool = False) -> None:
    """Fail now, before a long run, when ``path`` cannot be written (as a directory if ``directory``).

    Missing parent folders are fine (they are created when writing); the nearest existing one must
    be a directory in which a file can be created, which is tried with a temporary file.
    """
    p = Path(path)
    if p.exists():
        if directory and not p.is_dir():
            raise CLIError(f"{option}: {p} is not a directory")
        if not directory and p.is_dir():
            raise CLIError(f"{option}: {p} is a directory; expected a file name")
        if directory:
            _check_can_create(p, p, option)
            return
        try:
            with p.open("ab"):  # opens for writing without changing the file
                pass
        except OSError as exc:
            raise CLIError(f"{option}: cannot write {p} ({exc.strerror})") from None
        return
    base = p.absolute().parent
    while not base.exists():
        base = base.parent
    if not base.is_dir():
        raise CLIError(f"{option}: cannot create {p}: {base} is not a directory")
    _check_can_create(base, p, option)


def _check_can_create(base: Path, target: Path, option: str) -> None:
    try:
        fd, tmp = tempfile.mkstemp(dir=base, prefix=".fhgraph-check-")
    except OSError as exc:
        raise CLIError(f"{option}: cannot create {target}: cannot write in {base} ({exc.strerror})") from None
    os.close(fd)
    os.unlink(tmp)


def _write_json(doc, path):
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(doc, indent=1))
    except OSError as exc:
        raise CLIError(f"--json: cannot write {path} ({exc.strerror or exc})") from None
    print(f"wrote {path}")


def _run_sequence(seq, args, image_size=None, where=None) -> int:
    from .evaluation import EvaluationOptions, evaluate_sequence, format_tables

    where = where or seq.name

    pair = None if args.pair is None else tuple(args.pair)
    if pair is not None:
        for v in pair:
            if not 0 <= v < seq.n_views:
                raise CLIError(f"--pair: view {v} is not in 0..{seq.n_views - 1}")
        if pair[0] == pair[1]:
            raise CLIError("--pair: expected two different views")
        pair = tuple(sorted(pair))
    opts = EvaluationOptions(sigma=args.sigma, samples=args.samples, plane_threshold=args.plane_threshold,
                             detect_sigma=args.detect_sigma)
    if args.linked and args.planes != "3d":
        raise CLIError("--linked: needs global plane labels from the 3D points (--planes 3d)")
    if seq.P is None:
        raise CLIError(f"{where}: no cameras (<prefix>.<NNN>.P files); the evaluation compares with the "
                       "F of the calibrated cameras")
    if args.planes == "3d" and seq.points3d is None:
        raise CLIError(f"{where}: --planes 3d needs the 3D points (<prefix>.p3d); use --planes 2d")
    if args.linked:
        shared = (seq.tracks >= 0).astype(int)
        shared = shared.T @ shared  # shared[i, j]: tracks seen in views i and j
        if not np.any(np.triu(shared, 1) >= opts.min_points):
            raise CLIError(f"--linked: no pair of views shares at least {opts.min_points} tracks; nothing to link")
    if args.json:
        _check_output(args.json, "--json")
    if args.plot:
        _check_output(args.plot, "--plot", directory=True)
        try:
            importlib.import_module("matplotlib")
        except ImportError:
            raise CLIError("--plot: needs matplotlib (pip install 'fhgraph[plot]')") from None
    doc = evaluate_sequence(seq, planes=args.planes, image_size=image_size, options=opts,
                            progress=not args.no_progress, linked=args.linked)
    if pair is None:  # the first pair that was estimated (the paper's pair on the Corridor: see _corridor)
        if not doc["pairs"]:
            raise CLIError(f"{where}: no pair of views shares at least {opts.min_points} tracks; nothing to estimate")
        pair = tuple(doc["pairs"][0]["views"])
    print(format_tables(doc, pair=pair, paper=args.paper))
    if args.json:
        _write_json(doc, args.json)
    if args.plot:
        from .evaluation_plots import plot_evaluation

        for p in plot_evaluation(doc, seq, pair, args.plot):
            print(f"wrote {p}")
    return 0


def _corridor(args) -> int:
    from .datasets import corridor

    args.paper = True
    if args.pair is None:
        args.pair = [3, 4]  # the pair of the paper's Table II
    return _run_sequence(corridor(), args)


def _sequence(args) -> int:
    from .datasets import load_vgg

    try:
        seq = load_vgg(args.directory)
    except (OSError, ValueError) as exc:  # missing, not a directory, unreadable or malformed files
        raise CLIError(str(exc)) from None
    size = tuple(args.image_size) if args.image_size else seq.image_size
    if size is None:
        raise CLIError(f"{args.directory}: no images found; give their size with --image-size W H")
    args.paper = False
    return _run_sequence(seq, args, image_size=size, where=args.directory)


_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")  # a zip's first entry, or an empty zip
_NPY_MAGIC = b"\x93NUMPY"


def _read_npz(path: Path, label_column):
    """The arrays x1, x2 (and the labels) of an NPZ file; a damaged file is a CLIError."""
    try:
        with path.open("rb") as f:
            head = f.read(6)
    except OSError as exc:
        raise CLIError(f"{path}: cannot read ({exc.strerror})") from None
    if head.startswith(_NPY_MAGIC):
        raise CLIError(f"{path}: a single .npy array, not an NPZ archive (numpy.savez(path, x1=..., x2=...))")
    if not head.startswith(_ZIP_MAGIC):
        raise CLIError(f"{path}: not an NPZ archive (expected a zip file written by numpy.savez)")
    try:
        # our own file object: numpy leaves the file it opened unclosed when the archive is damaged
        with path.open("rb") as fid, np.load(fid, allow_pickle=False) as z:
            for name in ("x1", "x2"):
                if name not in z:
                    raise CLIError(f"{path}: array {name!r} is missing (found {sorted(z.files)})")
            arrays = {"x1": z["x1"], "x2": z["x2"]}
            if label_column is not None:
                if label_column not in z:
                    raise CLIError(f"{path}: array {label_column!r} (--labels) is missing (found {sorted(z.files)})")
                arrays["labels"] = z[label_column]
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise CLIError(f"{path}: cannot read the NPZ archive ({type(exc).__name__}: {exc})") from None
    return arrays


def _read_text(path: Path) -> str:
    """The file as text: UTF-8, with or without a byte order mark; anything else is a CLIError."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise CLIError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        start = exc.start + (3 if data.startswith(b"\xef\xbb\xbf") else 0)
        line = data.count(b"\n", 0, start) + 1
        raise CLIError(f"{path}: line {line}: not UTF-8 text (byte 0x{data[start]:02x}); save the file "
                       "as UTF-8") from None


def read_matches(path, label_column=None):
    """(x1, x2, labels or None) from a CSV or an NPZ file; a missing or malformed file is a CLIError.

    CSV: UTF-8 text (a byte order mark is skipped), a header row naming x1,y1,x2,y2[,label_column].
    NPZ: a ``numpy.savez`` archive with arrays x1, x2 (N, 2) [and label_column (N,)], pixels.
    Labels: k >= 0 plane k, -1 on no plane, -2 outlier (excluded; as the JSON of an estimate from raw
    matches writes them, so its labels can be read back).
    """
    path = Path(path)
    if path.is_dir():
        raise CLIError(f"{path}: is a directory; expected a CSV or NPZ file of matches")
    if not path.is_file():
        raise CLIError(f"{path}: no such file")
    if path.suffix.lower() == ".npz":
        arrays = _read_npz(path, label_column)
        for name, a in arrays.items():
            if not np.issubdtype(a.dtype, np.number):
                raise CLIError(f"{path}: array {name!r} is not numeric (dtype {a.dtype})")
            if not np.all(np.isfinite(a)):
                raise CLIError(f"{path}: array {name!r} has NaN or inf")
        x1, x2, labels = arrays["x1"], arrays["x2"], arrays.get("labels")
        for name, a in (("x1", x1), ("x2", x2)):
            if a.ndim != 2 or a.shape[1] != 2:
                raise CLIError(f"{path}: array {name!r}: expected shape (N, 2), pixel coordinates, got {a.shape}")
        if len(x1) != len(x2):
            raise CLIError(f"{path}: arrays 'x1' and 'x2': {len(x1)} and {len(x2)} rows; "
                           "expected one row per match in each")
        if not len(x1):
            raise CLIError(f"{path}: no matches (arrays 'x1' and 'x2' have 0 rows)")
        if labels is not None and labels.shape != (len(x1),):
            raise CLIError(f"{path}: array {label_column!r}: expected shape ({len(x1)},), one label per match, "
                           f"got {labels.shape}")
        return x1.astype(float), x2.astype(float), labels
    with io.StringIO(_read_text(path), newline="") as f:
        reader = csv.reader(f)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise CLIError(f"{path}: empty file (expected a header row x1,y1,x2,y2)") from None
        need = ["x1", "y1", "x2", "y2"] + ([label_column] if label_column else [])
        missing = [c for c in need if c not in header]
        if missing:
            raise CLIError(f"{path}: line 1: missing column(s) {missing}; header is {header}")
        idx = [header.index(c) for c in need]
        rows = []
        for line, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            vals = []
            for c, k in zip(need, idx):
                try:
                    v = float(row[k])
                except (IndexError, ValueError):
                    raise CLIError(f"{path}: line {line}: column {c!r}: expected a number, got "
                                   f"{row[k] if k < len(row) else 'nothing'!r}") from None
                if not np.isfinite(v):
                    raise CLIError(f"{path}: line {line}: column {c!r}: NaN or inf")
                vals.append(v)
            rows.append(vals)
    if not rows:
        raise CLIError(f"{path}: no matches after the header")
    a = np.array(rows)
    return a[:, 0:2], a[:, 2:4], (a[:, 4] if label_column else None)


def _float_or_nan(text: str) -> float:
    """The number in ``text``, NaN when it is none (the argument checks below then reject it)."""
    try:
        return float(text)
    except ValueError:
        return math.nan


def _sigma_arg(text: str):
    """--sigma: a positive number of pixels or 'estimate'."""
    if text == "estimate":
        return text
    value = _float_or_nan(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number of pixels or 'estimate', got {text!r}")
    return value


def _relief_arg(text: str):
    """--relief: a number of pixels >= 0 or 'estimate'."""
    if text == "estimate":
        return text
    value = _float_or_nan(text)
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected a number of pixels >= 0 or 'estimate', got {text!r}")
    return value


def _positive_float(text: str) -> float:
    value = _float_or_nan(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text!r}")
    return value


def _ratio_arg(text: str) -> float:
    value = _float_or_nan(text)
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text!r}")
    return value


def _int_at_least(minimum: int, what: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = minimum - 1
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return value

    return parse


_positive_int = _int_at_least(1, "a positive integer")
_seed_arg = _int_at_least(0, "a non-negative integer")


def _result_doc(r, covariance: bool = False) -> dict:
    """The JSON document of ``fhgraph estimate`` (and ``fhgraph images``): the result, outliers, covariances."""
    doc = r.to_dict()
    doc["outliers"] = int((~r.inliers).sum())
    if covariance:
        doc["covariance_H"] = {str(k): r.covariance_H(k).tolist() for k in r.H}
        if r.F is not None:  # none for a homography alone or a pure rotation
            doc["covariance_F"] = r.covariance_F().tolist()
            try:
                doc["covariance_e2"] = r.covariance_e2().tolist()
            except ValueError:
                doc["covariance_e2_homogeneous"] = r.covariance_e2(homogeneous=True).tolist()
    return doc


def _estimate(args) -> int:
    import fhgraph

    x1, x2, labels = read_matches(args.matches, args.labels)
    if args.json:
        _check_output(args.json, "--json")
    if args.covariance and args.method == "linear":
        raise CLIError("--covariance: the linear method has no covariance; use --method joint or separate")
    if args.covariance and not args.json:
        raise CLIError("--covariance: the covariances are written to the --json file; give --json PATH")
    try:  # --no-planes: a robust F alone from raw matches (wrong ones rejected, label -2)
        r = fhgraph.estimate(x1, x2, labels, method=args.method, sigma=args.sigma,
                             rng=args.seed if labels is None else None, planes=not args.no_planes,
                             relief=args.relief)
    except (ValueError, TypeError) as exc:
        raise CLIError(str(exc)) from None
    print(r.summary())
    if args.json:
        _write_json(_result_doc(r, args.covariance), args.json)
    return 0


def _read_K(path, option: str) -> np.ndarray:
    """Camera intrinsics from a 3x3 whitespace-separated text file (CLIError when it is not one)."""
    from ._checks import check_intrinsics

    try:
        K = np.loadtxt(path, ndmin=2)
    except (OSError, ValueError) as exc:
        raise CLIError(f"{option}: cannot read a 3x3 matrix from {path} ({exc})") from None
    if K.shape != (3, 3):
        raise CLIError(f"{option}: expected a 3x3 matrix of finite numbers in {path}, got shape {K.shape}")
    try:
        return check_intrinsics(K, f"{option} {path}")
    except ValueError as exc:
        raise CLIError(str(exc)) from None


def _images(args) -> int:
    import fhgraph

    if args.json:
        _check_output(args.json, "--json")
    if args.plot:
        _check_output(args.plot, "--plot")
        try:
            importlib.import_module("matplotlib")
        except ImportError:
            raise CLIError("--plot: needs matplotlib (pip install 'fhgraph[plot]')") from None
    # the intrinsics files are read before the matching (an error in them should not wait for it)
    if args.K2 and not args.K:
        raise CLIError("--K2: needs --K (the intrinsics of the first camera)")
    K1 = _read_K(args.K, "--K") if args.K else None
    K2 = _read_K(args.K2, "--K2") if args.K2 else K1
    try:
        m = fhgraph.match(args.image1, args.image2, detector=args.detector, ratio=args.ratio,
                          max_features=args.max_features, max_size=args.max_size)
    except FileNotFoundError as exc:
        raise CLIError(str(exc)) from None
    shrunk = f"; features on photos shrunk to at most {args.max_size} px" if args.max_size else ""
    print(f"{args.detector.upper()} matches (ratio < {args.ratio:g}, mutual nearest neighbours{shrunk}): {len(m.x1)}")
    if len(m.x1) < 8:
        raise CLIError(f"only {len(m.x1)} matches between {args.image1} and {args.image2}; F needs at least 8 "
                       "(are the photos of the same scene? try --ratio 0.9"
                       f"{' or --detector sift' if args.detector != 'sift' else ''})")
    try:
        r = fhgraph.estimate(m.x1, m.x2, None, sigma=args.sigma, rng=args.seed, K1=K1, K2=K2, relief=args.relief)
    except (ValueError, TypeError) as exc:
        raise CLIError(str(exc)) from None
    print(r.summary())
    if K1 is not None:
        from .summary import pose_summary

        print("calibrated pose (X2 = R X1 + t, |t| = 1; n_k^T X1 = 1 on plane k, baseline units):")
        print(pose_summary(r))
    if args.json:
        doc = _result_doc(r)
        doc["matches"] = {"x1": m.x1.tolist(), "x2": m.x2.tolist(), "ratio": m.ratio.tolist(),
                          "images": [str(args.image1), str(args.image2)], "detector": args.detector,
                          "max_size": args.max_size}
        _write_json(doc, args.json)
    if args.plot:
        from .plotting import save_matches_picture

        print(f"wrote {save_matches_picture(r, m.x1, m.x2, args.image1, args.image2, args.plot)}")
    return 0


def _demo(args) -> int:
    from . import estimate
    from .metrics import compatibility, epipolar_error, transfer_error
    from .simulate import simulate

    sc = simulate(args.planes, sigma=args.sigma, rng=args.seed)
    print(f"synthetic scene: {args.planes} plane(s) of 20 points, 20 points on no plane, sigma {args.sigma} px")
    print(f"{'method':10s} {'F err (18) px':>14s} {'H err (17) px':>14s} {'compatibility':>14s}")
    for method in ("joint", "separate", "linear"):
        r = estimate(sc.x1, sc.x2, sc.labels, method=method, sigma=args.sigma)
        he = np.mean([transfer_error(r.H[k], sc.x1_true[sc.labels == k], sc.x2_true[sc.labels == k]) for k in r.H])
        comp = max(compatibility(H, r.F) for H in r.H.values())
        print(f"{method:10s} {epipolar_error(r.F, sc.x1_true, sc.x2_true):14.4f} {he:14.4f} {comp:14.2e}")
    return 0


def _add_eval_args(p):
    p.add_argument("--pair", nargs=2, type=int, default=None, metavar=("I", "J"),
                   help="the pair of Table II (default: 3 4 for the Corridor, the paper's pair; for a sequence the "
                        "first pair of views sharing enough tracks)")
    p.add_argument("--planes", choices=["3d", "2d"], default="3d",
                   help="plane labels from RANSAC on the 3D points (global) or per-pair 2D detection")
    p.add_argument("--sigma", type=_positive_float, default=0.5, help="corner noise, px (default 0.5)")
    p.add_argument("--detect-sigma", type=_sigma_arg, default=None,
                   help="the label verification's noise level (and with --planes 2d the detection's), px, "
                        "or 'estimate' (per pair, from its matches); default: --sigma")
    p.add_argument("--samples", type=_positive_int, default=50_000,
                   help="Zhang distance samples each way (default 50000)")
    p.add_argument("--plane-threshold", type=_positive_float, default=None,
                   help="3D plane RANSAC distance, world units (default: 0.1 at the Corridor's scale)")
    p.add_argument("--json", metavar="PATH", help="write the full evaluation as JSON")
    p.add_argument("--plot", metavar="DIR", help="write PNG pictures to DIR")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--linked", action="store_true",
                   help="add LINKED: all pairs in one graph linked by homography composition")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fhgraph", description="Joint estimation of F and plane homographies.")
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("corridor", help="the paper's Corridor experiment on the bundled data (Tables II, III, H)")
    _add_eval_args(c)
    c.set_defaults(func=_corridor)
    s = sub.add_parser("sequence", help="the same evaluation on any VGG-format directory")
    s.add_argument("directory", help="folder of a VGG multiview sequence (corners, nview-corners, P, p3d)")
    s.add_argument("--image-size", nargs=2, type=_positive_int, metavar=("W", "H"),
                   help="image width and height, px (default: from the sequence's images)")
    _add_eval_args(s)
    s.set_defaults(func=_sequence)
    e = sub.add_parser("estimate", help="estimate F and homographies from a CSV or NPZ file of matches")
    e.add_argument("matches", help="CSV with header x1,y1,x2,y2[,label column] or NPZ with x1, x2[, labels]")
    g = e.add_mutually_exclusive_group()
    g.add_argument("--labels", metavar="COLUMN",
                   help="column (CSV) or array (NPZ) of plane labels, -1 = on no plane, -2 = outlier (excluded)")
    g.add_argument("--no-planes", action="store_true",
                   help="a robust F alone (wrong matches found and rejected, no planes)")
    e.add_argument("--method", choices=["joint", "separate", "linear"], default="joint",
                   help="joint (F and H in one graph, default), separate (F and each H alone) or linear")
    e.add_argument("--sigma", type=lambda t: "auto" if t == "auto" else _sigma_arg(t), default="auto",
                   help="noise, px, 'estimate' or 'auto' (default: 1 px with --labels, else measured from "
                        "the matches, see fhgraph.estimate)")
    e.add_argument("--covariance", action="store_true", help="also write the covariances")
    e.add_argument("--relief", type=_relief_arg, default=0.0,
                   help="each plane's relief, px, or 'estimate' (from its points; for facades that are not flat); "
                        "default 0: flat planes, the paper's model")
    e.add_argument("--seed", type=_seed_arg, default=0,
                   help="seed of the automatic plane and outlier detection (without --labels or --no-planes)")
    e.add_argument("--json", metavar="PATH", help="also write the estimate as JSON")
    e.set_defaults(func=_estimate)
    im = sub.add_parser("images", help="match two photos, then estimate F, the planes and the outliers")
    im.add_argument("image1", help="the first photo (any format OpenCV reads)")
    im.add_argument("image2", help="the second photo")
    im.add_argument("--sigma", type=lambda t: "auto" if t == "auto" else _sigma_arg(t), default="auto",
                    help="noise of the matches, px, 'auto' (the default, as fhgraph.estimate's: measured from the "
                         "matches, planes sought at 1 px at least, F and H refined last at the noise) or 'estimate' "
                         "(measured, and used for everything: finer planes, walls with relief in pieces)")
    im.add_argument("--detector", choices=["sift", "orb"], default="sift", help="features (default sift)")
    im.add_argument("--relief", type=_relief_arg, default=0.0,
                    help="each plane's relief, px, or 'estimate' (default 0: flat planes)")
    im.add_argument("--ratio", type=_ratio_arg, default=0.8, help="Lowe's ratio test bound, in (0, 1] (default 0.8)")
    im.add_argument("--max-features", type=_int_at_least(2, "an integer >= 2"), default=8000,
                    help="features per image (default 8000)")
    im.add_argument("--max-size", type=_int_at_least(64, "an integer >= 64"), default=None, metavar="PX",
                    help="shrink a photo whose longer side exceeds PX pixels before finding features (faster on "
                         "large photos; the matches stay in full-resolution pixels; default: full resolution)")
    im.add_argument("--seed", type=_seed_arg, default=0, help="seed of the plane and outlier detection")
    im.add_argument("--K", metavar="K.txt", help="intrinsics of both cameras (a 3x3 whitespace-separated matrix): "
                    "the calibrated estimate, printing R, t and the plane normals with their uncertainties")
    im.add_argument("--K2", metavar="K2.txt", help="intrinsics of the second camera when they differ from --K")
    im.add_argument("--plot", metavar="OUT.png", help="draw the matches coloured by plane, epipolar lines, epipoles")
    im.add_argument("--json", metavar="PATH", help="write the estimate as JSON (the schema of 'fhgraph estimate', "
                                                   "plus the matches)")
    im.set_defaults(func=_images)
    d = sub.add_parser("demo", help="joint vs separate vs linear on a synthetic scene")
    d.add_argument("--planes", type=_positive_int, default=3, help="number of planes (default 3)")
    d.add_argument("--sigma", type=_positive_float, default=1.0, help="noise added to the matches, px (default 1)")
    d.add_argument("--seed", type=_seed_arg, default=0, help="seed of the scene (default 0)")
    d.set_defaults(func=_demo)
    return p


def main(argv=None) -> int:
    """Run the command line; 0 on success, 2 for a usage or data error (one line on stderr), 141 when
    the reader of standard output went away (``fhgraph images A B | head``; no traceback)."""
    args = build_parser().parse_args(argv)
    try:
        code = args.func(args)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
        return code
    except (CLIError, ValueError) as exc:  # ValueError (with DegenerateError): data the library rejected
        message = " ".join(str(exc).split())
        print(f"fhgraph {args.command}: error: {message}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # what is still buffered for stdout goes nowhere (Python's own advice)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, as a shell reports a process killed by it


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
