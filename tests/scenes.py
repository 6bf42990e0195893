"""Small synthetic scenes shared by several test files."""

import numpy as np

from fhgraph.geometry import project

#: the intrinsics of :func:`pure_rotation` (f = 500 px, 512 x 512)
K_ROTATION = np.array([[500.0, 0, 256], [0, 500, 256], [0, 0, 1]])


def pure_rotation(rng, n: int, sigma: float):
    """(x1, x2, K, R): n points 7-9 units ahead seen by two cameras with the same centre, the second
    turned by 0.05 rad about y, noise sigma px; draws from the numpy Generator ``rng``."""
    X = rng.uniform(-1, 1, (n, 3)) + [0, 0, 8]
    a = 0.05
    R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    x1 = project(K_ROTATION @ np.hstack([np.eye(3), np.zeros((3, 1))]), X) + sigma * rng.normal(size=(n, 2))
    x2 = project(K_ROTATION @ np.hstack([R, np.zeros((3, 1))]), X) + sigma * rng.normal(size=(n, 2))
    return x1, x2, K_ROTATION, R
