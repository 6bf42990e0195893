"""Loader for the Oxford VGG multiview data format ("VGG Multiview Data", Visual Geometry Group).

Files of one sequence, in one directory, all plain whitespace-separated ASCII::

    <prefix>.<NNN>.corners   corners of view NNN, one "x y" per line, pixels (x = column, y = row,
                             top-left pixel (0, 0)); line r (0-based, blank lines skipped) is corner r
    <prefix>.<NNN>.P         3x4 camera of view NNN, 3 lines of 4 numbers, x ~ P [X; 1]
    <prefix>.nview-corners   one line per 3D point, one entry per view: the 0-based corner index in
                             that view's .corners file, or '*' when the point is not seen there
    <prefix>.p3d             3D points "X Y Z", line i <-> line i of nview-corners, world units
    <prefix>.<NNN>.{png,pgm,jpg}   images, beside the files or in an images/ subfolder (optional)

Some sets have no prefix (``001.corners``, ``001.P``, ``nview-corners``, ``p3d``) and the view numbers
may start at 000 or 001. Views are numbered 0, 1, ... by the numeric order of NNN; column k of
nview-corners is view k. The P files and p3d are optional (then ``P`` / ``points3d`` is None), but
when some P files exist every view must have one.
"""

from __future__ import annotations

import numbers
import os
import re
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Sequence", "load_vgg"]

IMAGE_EXTENSIONS = ("png", "pgm", "jpg")

_CORNERS = re.compile(r"^(?:(?P<prefix>.+)\.)?(?P<num>\d+)\.corners$")
_CAMERA = re.compile(r"^(?:(?P<prefix>.+)\.)?(?P<num>\d+)\.P$")
_NVIEW = re.compile(r"^(?:(?P<prefix>.+)\.)?nview-corners$")
_P3D = re.compile(r"^(?:(?P<prefix>.+)\.)?p3d$")
_INDEX = re.compile(r"^[0-9]+$")


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False, repr=False)
class Sequence:
    """One VGG multiview sequence: corners per view, tracks linking them, cameras and 3D points.

    Arrays are read-only; :meth:`pair` returns fresh (writable) copies.

    Attributes:
        name: the file prefix (e.g. "bt"), or the directory name for a set without prefix.
        view_names: V names, the file stems of the views, e.g. "bt.000" (or "001" without prefix).
        corners: V arrays (M_i, 2) of corner coordinates in view i, pixels, x = column, y = row.
        P: V cameras (3, 4), x ~ P [X; 1] in pixels, or None when the set has no P files.
        tracks: (T, V) int array; tracks[t, i] is the row of corners[i] that sees 3D point t, -1 if
            point t is not seen in view i.
        points3d: (T, 3) 3D points in the world frame of P (units of the reconstruction), or None.
        image_paths: V entries, the image file of view i or None when none was found.
        image_size: (W, H) in pixels of the images, or None when there are none.
        directory: the directory the sequence was read from (None if built in memory).
    """

    name: str
    view_names: list
    corners: list
    P: list | None
    tracks: np.ndarray
    points3d: np.ndarray | None
    image_paths: list
    image_size: tuple | None
    directory: Path | None = None

    def __post_init__(self) -> None:
        V = len(self.view_names)
        if len(self.corners) != V:
            raise ValueError(f"corners: expected {V} arrays (one per view), got {len(self.corners)}")
        corners = []
        for i, c in enumerate(self.corners):
            c = np.asarray(c, dtype=float).reshape(-1, 2) if np.size(c) == 0 else np.asarray(c, dtype=float)
            if c.ndim != 2 or c.shape[1] != 2:
                raise ValueError(f"corners[{i}]: expected shape (M, 2), got {c.shape}")
            corners.append(_readonly(c))
        object.__setattr__(self, "corners", corners)
        object.__setattr__(self, "view_names", [str(v) for v in self.view_names])
        if self.P is not None:
            if len(self.P) != V:
                raise ValueError(f"P: expected {V} cameras (one per view), got {len(self.P)}")
            Ps = []
            for i, P in enumerate(self.P):
                P = np.asarray(P, dtype=float)
                if P.shape != (3, 4):
                    raise ValueError(f"P[{i}]: expected shape (3, 4), got {P.shape}")
                Ps.append(_readonly(P))
            object.__setattr__(self, "P", Ps)
        tracks = np.asarray(self.tracks)
        if tracks.size == 0:
            tracks = tracks.reshape(0, V)
        if tracks.ndim != 2 or tracks.shape[1] != V:
            raise ValueError(f"tracks: expected shape (T, {V}), got {tracks.shape}")
        if not np.issubdtype(tracks.dtype, np.integer):
            raise ValueError(f"tracks: expected an integer array, got dtype {tracks.dtype}")
        for i in range(V):
            col = tracks[:, i]
            if np.any(col < -1) or np.any(col >= len(corners[i])):
                raise ValueError(f"tracks[:, {i}]: entries must be -1 or rows of corners[{i}] (0..{len(corners[i]) - 1})")
        object.__setattr__(self, "tracks", _readonly(tracks.astype(np.int64)))
        if self.points3d is not None:
            X = np.asarray(self.points3d, dtype=float)
            if X.shape != (len(tracks), 3):
                raise ValueError(f"points3d: expected shape ({len(tracks)}, 3), got {X.shape}")
            object.__setattr__(self, "points3d", _readonly(X))
        if len(self.image_paths) != V:
            raise ValueError(f"image_paths: expected {V} entries (one per view), got {len(self.image_paths)}")
        object.__setattr__(self, "image_paths", [None if p is None else Path(p) for p in self.image_paths])
        if self.image_size is not None:
            object.__setattr__(self, "image_size", (int(self.image_size[0]), int(self.image_size[1])))

    @property
    def n_views(self) -> int:
        """Number of views V."""
        return len(self.view_names)

    def __repr__(self) -> str:
        return (
            f"Sequence(name={self.name!r}, n_views={self.n_views}, n_tracks={len(self.tracks)}, "
            f"cameras={self.P is not None}, points3d={self.points3d is not None}, image_size={self.image_size})"
        )

    def _view(self, i, name: str) -> int:
        if isinstance(i, bool) or not isinstance(i, numbers.Integral):
            raise TypeError(f"{name}: expected an int view index, got {type(i).__name__}")
        if not 0 <= i < self.n_views:
            raise ValueError(f"{name}: view index must be in 0..{self.n_views - 1}, got {i}")
        return int(i)

    def pair(self, i: int, j: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Matched corners of views i and j: the tracks seen in both.

        Returns:
            x1: (n, 2) corners in view i, pixels.
            x2: (n, 2) the corresponding corners in view j, pixels (x2[k] matches x1[k]).
            track_rows: (n,) int, sorted ascending, the rows of ``tracks`` (and ``points3d``).
        """
        i = self._view(i, "i")
        j = self._view(j, "j")
        rows = np.flatnonzero((self.tracks[:, i] >= 0) & (self.tracks[:, j] >= 0))
        return self.corners[i][self.tracks[rows, i]], self.corners[j][self.tracks[rows, j]], rows

    def image(self, i: int) -> np.ndarray:
        """Image of view i as a (H, W) uint8 grayscale array (read with cv2.imread on each call).

        Raises:
            FileNotFoundError: view i has no image file (the message names the view).
            ValueError: the file exists but OpenCV cannot decode it.
        """
        i = self._view(i, "i")
        path = self.image_paths[i]
        if path is None:
            where = "" if self.directory is None else f" in {self.directory} or {self.directory / 'images'}"
            looked = ", ".join(f"{self.view_names[i]}.{e}" for e in IMAGE_EXTENSIONS)
            raise FileNotFoundError(f"view {i} ({self.view_names[i]}): no image file (looked for {looked}{where})")
        if not path.is_file():
            raise FileNotFoundError(f"view {i} ({self.view_names[i]}): image file {path} does not exist")
        import cv2  # the loaders are the only layer that touches OpenCV; imported when needed

        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise ValueError(f"view {i} ({self.view_names[i]}): OpenCV cannot read the image {path}")
        return img


# --------------------------------------------------------------------------------------- parsing


def _lines(path: Path) -> list[tuple[int, list[str]]]:
    """(1-based line number, tokens) of the non-blank lines of a text file."""
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a text file ({exc})") from None
    return [(k, line.split()) for k, line in enumerate(text.splitlines(), start=1) if line.strip()]


def _numbers(path: Path, ncols: int, what: str) -> np.ndarray:
    """(N, ncols) float array from a file of ``ncols`` numbers per non-blank line."""
    rows = []
    for k, tokens in _lines(path):
        if len(tokens) != ncols:
            raise ValueError(f"{path}: line {k}: expected {ncols} numbers ({what}), got {len(tokens)} columns")
        row = []
        for tok in tokens:
            try:
                value = float(tok)
            except ValueError:
                raise ValueError(f"{path}: line {k}: {tok!r} is not a number") from None
            if not np.isfinite(value):
                raise ValueError(f"{path}: line {k}: {tok!r} is not a finite number")
            row.append(value)
        rows.append(row)
    return np.array(rows, dtype=float).reshape(-1, ncols)


def _read_corners(path: Path) -> np.ndarray:
    return _numbers(path, 2, "x y")


def _read_camera(path: Path) -> np.ndarray:
    P = _numbers(path, 4, "one row of the 3x4 camera")
    if P.shape[0] != 3:
        raise ValueError(f"{path}: expected 3 rows of 4 numbers (a 3x4 camera), got {P.shape[0]} rows")
    return P


def _read_tracks(path: Path, corners: list[np.ndarray], view_names: list[str]) -> np.ndarray:
    V = len(corners)
    rows = []
    for k, tokens in _lines(path):
        if len(tokens) != V:
            raise ValueError(f"{path}: line {k}: expected {V} entries (one per view), got {len(tokens)} columns")
        row = []
        for v, tok in enumerate(tokens):
            if tok == "*":
                row.append(-1)
                continue
            if not _INDEX.match(tok):
                raise ValueError(
                    f"{path}: line {k}, column {v + 1} (view {view_names[v]}): {tok!r} is not a corner "
                    "index (a non-negative integer) or '*'"
                )
            idx = int(tok)
            if idx >= len(corners[v]):
                raise ValueError(
                    f"{path}: line {k}, column {v + 1} (view {view_names[v]}): corner index {idx} is out of "
                    f"range of {view_names[v]}.corners, which has {len(corners[v])} corners (0-based indices)"
                )
            row.append(idx)
        rows.append(row)
    return np.array(rows, dtype=np.int64).reshape(-1, V)


# ---------------------------------------------------------------------------------- image sizes


def _png_size(data: bytes) -> tuple[int, int] | None:
    if len(data) >= 24 and data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR":
        return struct.unpack(">II", data[16:24])
    return None


def _pnm_size(data: bytes) -> tuple[int, int] | None:
    if len(data) < 2 or data[0:1] != b"P" or data[1:2] not in b"123456":
        return None
    tokens: list[bytes] = []
    pos = 2
    while len(tokens) < 2 and pos < len(data):
        ch = data[pos : pos + 1]
        if ch == b"#":  # comment to the end of the line
            end = data.find(b"\n", pos)
            pos = len(data) if end < 0 else end + 1
        elif ch.isspace():
            pos += 1
        else:
            end = pos
            while end < len(data) and not data[end : end + 1].isspace() and data[end : end + 1] != b"#":
                end += 1
            tokens.append(data[pos:end])
            pos = end
    if len(tokens) == 2 and all(t.isdigit() for t in tokens):
        return int(tokens[0]), int(tokens[1])
    return None


_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    if data[:2] != b"\xff\xd8":
        return None
    pos = 2
    while pos + 4 <= len(data):
        if data[pos] != 0xFF:
            return None
        marker = data[pos + 1]
        if marker == 0xFF:  # fill byte
            pos += 1
            continue
        if marker in (0x01,) or 0xD0 <= marker <= 0xD7:  # markers without a length
            pos += 2
            continue
        (length,) = struct.unpack(">H", data[pos + 2 : pos + 4])
        if marker in _SOF and pos + 9 <= len(data):
            h, w = struct.unpack(">HH", data[pos + 5 : pos + 9])
            return w, h
        pos += 2 + length
    return None


def _image_size(path: Path) -> tuple[int, int]:
    """(W, H) of an image from its header (PNG, PGM/PPM, JPEG), else by decoding it with OpenCV."""
    data = path.read_bytes()
    for reader in (_png_size, _pnm_size, _jpeg_size):
        size = reader(data)
        if size is not None and size[0] > 0 and size[1] > 0:
            return int(size[0]), int(size[1])
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"{path}: OpenCV cannot read this image")
    return int(img.shape[1]), int(img.shape[0])


def _find_image(directory: Path, stem: str) -> Path | None:
    for folder in (directory, directory / "images"):
        for ext in IMAGE_EXTENSIONS:
            candidate = folder / f"{stem}.{ext}"
            if candidate.is_file():
                return candidate
    return None


# ----------------------------------------------------------------------------------------- loader


def _describe(prefix: str | None) -> str:
    return "(no prefix)" if prefix is None else repr(prefix)


def load_vgg(directory: str | os.PathLike, *, prefix: str | None = None) -> Sequence:
    """Read one sequence in the VGG multiview format (see the module docstring for the files).

    Args:
        directory: folder holding the files.
        prefix: file prefix to read ("bt" for bt.000.corners, "" for files without a prefix); needed
            only when the folder holds several sequences. None: the only one present.

    Returns:
        The :class:`Sequence`; views in the numeric order of their file numbers.

    Raises:
        FileNotFoundError: ``directory`` does not exist or holds no VGG files.
        NotADirectoryError: ``directory`` is a file.
        ValueError: a malformed file (the message names the file and the line: wrong number of
            columns, a non-number, a corner index out of range of its .corners file), a missing file
            (no nview-corners, a view without a P file when others have one, a P file without its
            corners file), p3d and nview-corners of different lengths, duplicate view numbers,
            several prefixes and ``prefix`` not given, or images of different sizes.
    """
    if not isinstance(directory, (str, os.PathLike)):
        raise TypeError(f"directory: expected a str or os.PathLike, got {type(directory).__name__}")
    if prefix is not None and not isinstance(prefix, str):
        raise TypeError(f"prefix: expected a str or None, got {type(prefix).__name__}")
    directory = Path(directory)
    if not directory.exists():
        raise FileNotFoundError(f"directory: {directory} does not exist")
    if not directory.is_dir():
        raise NotADirectoryError(f"directory: {directory} is not a directory")

    names = sorted(p.name for p in directory.iterdir() if p.is_file())
    corners_files: dict[str | None, list[tuple[int, str]]] = {}
    camera_files: dict[str | None, list[tuple[int, str]]] = {}
    others = []
    for n in names:
        if m := _CORNERS.match(n):
            corners_files.setdefault(m["prefix"], []).append((int(m["num"]), n))
        elif m := _CAMERA.match(n):
            camera_files.setdefault(m["prefix"], []).append((int(m["num"]), n))
        elif _NVIEW.match(n) or _P3D.match(n):
            others.append(n)
    if not corners_files:
        found = sorted(n for group in camera_files.values() for _, n in group) + others
        if found:
            raise ValueError(f"{directory}: no <prefix>.<NNN>.corners files, but found {', '.join(found[:5])}")
        raise FileNotFoundError(f"{directory}: no VGG multiview files (<prefix>.<NNN>.corners, nview-corners, ...)")

    if prefix is None:
        if len(corners_files) > 1:
            listed = ", ".join(sorted(_describe(p) for p in corners_files))
            raise ValueError(f"{directory}: holds several sequences (prefixes {listed}); pass prefix=")
        (key,) = corners_files
    else:
        key = prefix or None
        if key not in corners_files:
            listed = ", ".join(sorted(_describe(p) for p in corners_files))
            raise ValueError(f"prefix: no {_describe(key)} .corners files in {directory} (found prefixes {listed})")

    views = sorted(corners_files[key])
    nums = [num for num, _ in views]
    for a, b in zip(views, views[1:]):
        if a[0] == b[0]:
            raise ValueError(f"{directory}: {a[1]} and {b[1]} have the same view number {a[0]}")
    view_names = [n[: -len(".corners")] for _, n in views]
    corners = [_read_corners(directory / n) for _, n in views]

    P = None
    cams = sorted(camera_files.get(key, []))
    if cams:
        by_num: dict[int, str] = {}
        for num, n in cams:
            if num in by_num:
                raise ValueError(f"{directory}: {by_num[num]} and {n} have the same view number {num}")
            if num not in nums:
                raise ValueError(f"{directory / n}: camera of a view without a corners file (no view number {num})")
            by_num[num] = n
        missing = [name for num, name in zip(nums, view_names) if num not in by_num]
        if missing:
            raise ValueError(f"{directory / (missing[0] + '.P')}: missing (the other views have P files)")
        P = [_read_camera(directory / by_num[num]) for num in nums]

    stem = "" if key is None else f"{key}."
    nview_path = directory / f"{stem}nview-corners"
    if not nview_path.is_file():
        raise ValueError(f"{nview_path}: missing (the corner matches of {_describe(key)} are required)")
    tracks = _read_tracks(nview_path, corners, view_names)

    points3d = None
    p3d_path = directory / f"{stem}p3d"
    if p3d_path.is_file():
        points3d = _numbers(p3d_path, 3, "X Y Z")
        if len(points3d) != len(tracks):
            raise ValueError(
                f"{p3d_path}: has {len(points3d)} points but {nview_path.name} has {len(tracks)} rows "
                "(one row per 3D point)"
            )

    image_paths = [_find_image(directory, v) for v in view_names]
    image_size = None
    first = None
    for path in image_paths:
        if path is None:
            continue
        size = _image_size(path)
        if image_size is None:
            image_size, first = size, path
        elif size != image_size:
            raise ValueError(f"{path}: image size {size} differs from {image_size} of {first} (W, H)")

    return Sequence(
        name=key if key is not None else directory.resolve().name,
        view_names=view_names,
        corners=corners,
        P=P,
        tracks=tracks,
        points3d=points3d,
        image_paths=image_paths,
        image_size=image_size,
        directory=directory,
    )
