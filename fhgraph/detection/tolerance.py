"""The label conventions of automatic estimation and each plane's own tolerance (its relief).

Labels: k >= 0 = on plane k, -1 (:data:`NO_PLANE`) = a correct match on no plane (the epipolar term),
-2 (:data:`OUTLIER`) = a wrong match (fails the epipolar test; takes no part in the estimate). Labels
returned by ``fhgraph.estimate(labels=None)`` can be passed back in: -2 is excluded there.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import sampson_H

__all__ = ["NO_PLANE", "OUTLIER", "plane_tolerances"]

#: label of a correct match on no plane
NO_PLANE = -1
#: label of a wrong match (an outlier of the epipolar geometry), excluded from every estimate
OUTLIER = -2


def plane_tolerances(H: dict, x1, x2, labels, sigma: float) -> dict:
    """Each plane's relief tau_k (pixels): the robust excess of its homography errors over the noise.

    For the matches of plane k, S_H,k / (sigma^2 + tau_k^2) is about chi-square with 2 degrees of
    freedom (Sampson error (15)), whose median is 2 ln 2; so sigma_k^2 = median(S_H,k) / (2 ln 2) and
    tau_k = sqrt(max(sigma_k^2 - sigma^2, 0)): 0 for a plane flat within the noise, the RMS
    deviation from the plane (at the scale of the image, along both coordinates) for a facade with
    relief. A plane's re-assignment tolerance is then sigma^2 + tau_k^2 (``fhgraph.estimate``).
    This is the one place the tolerance comes from: a relief model of the refinement can replace it.

    Args:
        H: dict plane id -> (3, 3) homography in pixels (x2 ~ H x1).
        x1, x2: (N, 2) pixel coordinates; labels: (N,) ints (plane ids, -1, -2).
        sigma: the matches' noise, pixels (per coordinate).

    Returns:
        dict plane id -> tau_k in pixels (0.0 for a plane with fewer than 4 matches).
    """
    out = {}
    for k, Hk in H.items():
        m = labels == k
        if m.sum() < 4:
            out[k] = 0.0
            continue
        s2 = float(np.median(sampson_H(Hk, x1[m], x2[m]))) / (2.0 * math.log(2.0))
        out[k] = math.sqrt(max(s2 - sigma**2, 0.0))
    return out
