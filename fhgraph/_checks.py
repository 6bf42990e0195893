"""Input checking: one place that turns misuse into ValueError/TypeError naming the argument."""

from __future__ import annotations

import numbers

import numpy as np

__all__ = ["as_rng", "check_points", "check_pair", "check_labels", "check_sigma", "check_choice", "check_int",
           "check_matrix3", "check_intrinsics", "check_probability", "check_noise_scale", "check_noise_floor", "span",
           "plain", "MIN_SPAN_SIGMAS", "MIN_SIGMA_SHARE"]


def plain(value):
    """A numpy scalar as the Python number (or bool, str) it holds, for messages: 2.0, not np.float32(2.0)."""
    return value.item() if isinstance(value, np.generic) else value


def _shown(value) -> str:
    """The type of a wrong value, and the value itself when it is short (a number, bool or string)."""
    v = plain(value)
    if isinstance(v, (numbers.Number, str)) and len(repr(v)) <= 40:
        return f"{type(value).__name__} {v!r}"
    return type(value).__name__


def as_rng(rng) -> np.random.Generator:
    """numpy Generator from a Generator, an int seed or None."""
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, (bool, np.bool_)):
        raise TypeError(f"rng: expected a numpy.random.Generator, an int seed or None, got {type(rng).__name__}")
    if isinstance(rng, (numbers.Integral, np.integer)) and rng < 0:
        raise ValueError(f"rng: expected a non-negative int seed, got {int(rng)}")
    if rng is None or isinstance(rng, (numbers.Integral, np.integer)):
        return np.random.default_rng(rng)
    raise TypeError(f"rng: expected a numpy.random.Generator, an int seed or None, got {type(rng).__name__}")


def check_points(x, name: str) -> np.ndarray:
    """(N, 2) float64 array from (N, 2) or OpenCV's (N, 1, 2), any real dtype; finite."""
    if x is None or isinstance(x, (str, bytes)):
        raise TypeError(f"{name}: expected an (N, 2) array of pixel coordinates, got {type(x).__name__}")
    try:
        a = np.asarray(x)
    except Exception as exc:  # pragma: no cover - numpy raises for ragged input
        raise TypeError(f"{name}: expected an (N, 2) array of pixel coordinates ({exc})") from None
    if a.dtype == object or not (np.issubdtype(a.dtype, np.number) or a.dtype == bool):
        raise TypeError(f"{name}: expected a numeric (N, 2) array, got dtype {a.dtype}")
    if np.issubdtype(a.dtype, np.complexfloating):
        raise TypeError(f"{name}: expected real coordinates, got dtype {a.dtype}")
    if a.ndim == 3 and a.shape[1] == 1 and a.shape[2] == 2:
        a = a[:, 0, :]
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"{name}: expected shape (N, 2) or (N, 1, 2), got {a.shape}")
    if np.issubdtype(a.dtype, np.timedelta64) or np.issubdtype(a.dtype, np.datetime64):
        raise TypeError(f"{name}: expected real coordinates, got dtype {a.dtype}")
    with np.errstate(over="ignore", invalid="ignore"):
        a = a.astype(np.float64)
    if not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.all(np.isfinite(a), axis=1))
        raise ValueError(f"{name}: expected finite coordinates, got NaN or inf in rows {bad[:10].tolist()}")
    if a.size and np.abs(a).max() > 1e12:
        raise ValueError(f"{name}: expected pixel coordinates of magnitude below 1e12, got {np.abs(a).max():.3g}")
    return a


def check_pair(x1, x2) -> tuple[np.ndarray, np.ndarray]:
    """Both point arrays checked, of one length N >= 1."""
    a, b = check_points(x1, "x1"), check_points(x2, "x2")
    if len(a) != len(b):
        raise ValueError(f"x1 and x2: expected the same number of points, got {len(a)} and {len(b)}")
    if len(a) == 0:
        raise ValueError("x1, x2: expected at least one point match, got none")
    return a, b


def check_labels(labels, n: int) -> np.ndarray:
    """(n,) int labels: plane ids >= 0, -1 (a match on no plane) or -2 (an outlier, a wrong match,
    excluded from the estimate); integral floats accepted."""
    what = "-1 or plane ids >= 0"
    if isinstance(labels, (str, bytes)) or not hasattr(labels, "__len__"):
        raise TypeError(f"labels: expected an (N,) array of integers, got {type(labels).__name__}")
    a = np.asarray(labels)
    if a.dtype == object or a.dtype == bool or not np.issubdtype(a.dtype, np.number) \
            or np.issubdtype(a.dtype, np.complexfloating):
        raise TypeError(f"labels: expected integers ({what}), got dtype {a.dtype}")
    if a.ndim != 1 or len(a) != n:
        raise ValueError(f"labels: expected shape ({n},), one label per point, got {a.shape}")
    if np.issubdtype(a.dtype, np.floating):
        if not np.all(np.isfinite(a)) or np.any(a != np.round(a)):
            bad = a[~np.isfinite(a) | (a != np.round(a))]
            raise ValueError(f"labels: expected integral values ({what}), got {bad[:5].tolist()}")
    if a.size and np.min(a) < -2:
        raise ValueError(f"labels: expected -1 (no plane), -2 (outlier) or plane ids >= 0, "
                         f"got {np.unique(a[a < -2])[:5].tolist()}")
    if a.size and np.max(a) > 2**62:
        raise ValueError(f"labels: expected plane ids below 2**62, got {a[a > 2**62][:5].tolist()}")
    a = a.astype(np.int64)
    if np.any(a < -2):
        raise ValueError(f"labels: expected -1 (no plane), -2 (outlier) or plane ids >= 0, "
                         f"got {np.unique(a[a < -2])[:5].tolist()}")
    return a


def check_sigma(sigma, name: str = "sigma", allow_estimate: bool = False):
    """A positive finite number of pixels (or the string 'estimate' where allowed)."""
    if isinstance(sigma, str):
        if allow_estimate and sigma == "estimate":
            return sigma
        raise ValueError(f"{name}: expected a positive number of pixels"
                         + (" or 'estimate'" if allow_estimate else "") + f", got {plain(sigma)!r}")
    if isinstance(sigma, bool) or not isinstance(sigma, (numbers.Real, np.floating, np.integer)):
        raise TypeError(f"{name}: expected a positive number of pixels, got {type(sigma).__name__}")
    try:
        s = float(sigma)
    except OverflowError:
        raise ValueError(f"{name}: expected a positive finite number of pixels, got {plain(sigma)!r}") from None
    if not np.isfinite(s) or s <= 0:
        raise ValueError(f"{name}: expected a positive finite number of pixels, got {plain(sigma)!r}")
    return s


#: matches must span at least this many sigma (the larger side of their bounding box, in the view where it
#: is larger): pixel noise on normalized or metric coordinates fails it (see :func:`check_noise_scale`)
MIN_SPAN_SIGMAS = 16.0


def span(x1, x2) -> float:
    """The larger side of the bounding box of the (N, 2) matches x1, x2, in the view where it is larger.
    (Column by column: numpy's reductions over axis 0 of an (N, 2) array are 30x slower, 6 ms at 10^5.)"""
    return float(max(c.max() - c.min() for x in (x1, x2) for c in (x[:, 0], x[:, 1])))


#: ... and at most 1 / MIN_SIGMA_SHARE sigma: residuals in units of a smaller sigma overflow when squared
#: (sigma = 1e-300 px: GTSAM's LM made no step, with NaN costs, and the initial cost was NaN)
MIN_SIGMA_SHARE = 1e-100


def check_noise_floor(x1, x2, sigma: float, name: str = "sigma", extent: float | None = None) -> None:
    """ValueError naming ``name`` when sigma is below MIN_SIGMA_SHARE of the matches' extent (not a noise
    level: its squared whitened residuals overflow); ``extent``: :func:`span` of x1, x2 if known."""
    extent = span(x1, x2) if extent is None else extent
    if sigma < MIN_SIGMA_SHARE * extent:
        raise ValueError(f"{name}: {plain(sigma):.3g} is below {MIN_SIGMA_SHARE:g} of the extent of the matches "
                         f"({extent:.3g} units): residuals in units of it overflow when squared; for exact "
                         "(noise-free) matches pass a small noise level such as 1e-9 of the extent")


def check_noise_scale(x1, x2, sigma: float, name: str = "sigma", what: str = "", points: str = "x1, x2",
                      extent: float | None = None) -> None:
    """ValueError naming ``name`` when the matches span fewer than MIN_SPAN_SIGMAS sigma in both views:
    a noise level in pixels (1 px by default) on normalized or metric coordinates, where the degeneracy
    tests at the noise call every plane collinear and the covariances are in the wrong units. Real pixel
    matches span hundreds of pixels; normalized coordinates span up to 2 tan(FOV / 2), below 16 for any
    field of view under 166 degrees. ``what``: how sigma was chosen, ``points``: the points' argument
    names, for the message; ``extent``: :func:`span` of x1, x2 if known. Also :func:`check_noise_floor`."""
    extent = span(x1, x2) if extent is None else extent
    check_noise_floor(x1, x2, sigma, name, extent)
    if 0 < extent < MIN_SPAN_SIGMAS * sigma:  # (every match at one point: degenerate, the caller's to say)
        raise ValueError(f"{name}: {plain(sigma):.3g}{what} is more than 1/{MIN_SPAN_SIGMAS:g} of the extent of the "
                         f"matches ({points} span at most {extent:.3g} units in either view): not pixel coordinates? "
                         "Pass sigma as the noise level in their units (normalized coordinates of a camera of "
                         "focal length f px: sigma = 1 / f)")


def check_int(value, name: str, minimum: int) -> int:
    """An integer (numpy integers accepted, bools not) >= minimum."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name}: expected an int, got {_shown(value)}")
    if value < minimum:
        raise ValueError(f"{name}: expected an int >= {minimum}, got {plain(value)!r}")
    return int(value)


def check_probability(p, name: str) -> float:
    """A probability strictly between 0 and 1 (a level or a confidence), as a float."""
    if isinstance(p, bool) or not isinstance(p, numbers.Real):
        raise TypeError(f"{name}: expected a probability strictly between 0 and 1, got {type(p).__name__}")
    p = float(p)
    if not 0.0 < p < 1.0:
        raise ValueError(f"{name}: expected a probability strictly between 0 and 1, got {p!r}")
    return p


def check_choice(value, name: str, choices: tuple[str, ...]) -> str:
    """One of ``choices`` (a numpy string is returned as a str)."""
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{name}: expected one of {', '.join(repr(c) for c in choices)}, got {plain(value)!r}")
    return str(value)


def check_matrix3(M, name: str) -> np.ndarray:
    """A finite (3, 3) float matrix that is not zero, scaled to max |entry| = 1 (for up-to-scale F, H)."""
    try:
        complex_values = np.iscomplexobj(M)  # a ragged list raises here already
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected a (3, 3) numeric matrix, got {type(M).__name__}") from None
    if complex_values:
        raise TypeError(f"{name}: expected a real (3, 3) matrix, got complex values")
    try:
        a = np.asarray(M, dtype=float)
    except OverflowError:
        raise ValueError(f"{name}: expected a finite non-zero (3, 3) matrix") from None
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected a (3, 3) numeric matrix, got {type(M).__name__}") from None
    if a.shape != (3, 3):
        raise ValueError(f"{name}: expected shape (3, 3), got {a.shape}")
    if not np.all(np.isfinite(a)) or not np.any(a):
        raise ValueError(f"{name}: expected a finite non-zero (3, 3) matrix")
    return a / np.abs(a).max()  # scale-free: F and H are defined up to scale


def check_intrinsics(K, name: str) -> np.ndarray:
    """Camera intrinsics (3, 3) scaled to K[2, 2] = 1: finite, last row (0, 0, k != 0), positive focal
    lengths K[0, 0], K[1, 1] after the scaling, invertible."""
    K = check_matrix3(K, name)
    if K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] == 0:
        raise ValueError(f"{name}: expected intrinsics with last row (0, 0, k), k != 0, got {K[2].tolist()}")
    K = K / K[2, 2]
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        # cv2.decomposeProjectionMatrix and other RQ decompositions can return K with a negative
        # diagonal: the camera frame is then turned by 180 degrees about its axis (both negative) or
        # mirrored (one), and R, t and the normals would come back in that frame, or not be a rotation
        raise ValueError(f"{name}: expected positive focal lengths K[0, 0], K[1, 1] (scaled to K[2, 2] = 1), got "
                         f"{K[0, 0]:.6g} and {K[1, 1]:.6g}; an RQ decomposition P = K [R | t] has this sign "
                         "freedom: use K D and D R with D = diag(sign(K[0, 0]), sign(K[1, 1]), 1), or "
                         "fhgraph.geometry.essential.intrinsics_from_camera(P)")
    if abs(np.linalg.det(K)) < 1e-12 * np.abs(K).max() ** 2:
        raise ValueError(f"{name}: the intrinsics are singular (det {np.linalg.det(K):.3g})")
    return K
