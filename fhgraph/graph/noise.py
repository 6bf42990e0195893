"""The noise model of a pair's residuals, separate from the two-view model that predicts them.

Every data factor gets its noise from a :class:`ResidualNoise`: a standard deviation per residual
group (the points on no plane, or the points of one plane) in the normalized frame, and optional
per-point whitening. The isotropic model of the paper is one sigma for every group; the separate
estimates with ``sigma="estimate"`` give F and each H_k their own; per-point scalar weights carry
the IRLS weights of a robust loss; per-point 2x2 whitening matrices (homography residuals) are the
hook for anisotropic plane noise such as the relief of a plane that is not flat. A model
(:mod:`fhgraph.graph.models`) asks for a group's sigma and whitening and passes them to the factor
builders of :mod:`fhgraph.graph.factors`; it never builds a noise model itself.

Groups are named "off" (joint: the points on no plane), "all" (separate: F on every point) and the
plane position k (0, 1, ...).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["ResidualNoise"]


@dataclass(frozen=True)
class ResidualNoise:
    """Noise of the residuals of one view pair, in the normalized frame.

    Attributes:
        sigma: standard deviation of every residual (pixels times the frame's scale s).
        group_sigma: optional per-group overrides (group name -> sigma).
        weights: optional per-group (N_g,) square roots of per-point weights (IRLS), multiplying
            each point's residual rows.
        whitening: optional per-group (N_g, 2, 2) matrices W_i applied to each point's two homography
            residual rows (r_i -> W_i r_i), in units of sigma (identity = isotropic).
    """

    sigma: float
    group_sigma: dict = field(default_factory=dict)
    weights: dict = field(default_factory=dict)
    whitening: dict = field(default_factory=dict)

    def sigma_of(self, group) -> float:
        """The standard deviation of group ``group``'s residuals."""
        return self.group_sigma.get(group, self.sigma)

    def weights_of(self, group):
        """(N_g,) square-root weights of the group's points, or None."""
        return self.weights.get(group)

    def whitening_of(self, group):
        """(N_g, 2, 2) per-point whitening of a plane group's residual rows, or None."""
        return self.whitening.get(group)

    def scaled(self, sigma: float, group_sigma: dict | None = None) -> ResidualNoise:
        """The same noise with a new sigma (and group sigmas)."""
        return ResidualNoise(float(sigma), dict(group_sigma or {}), self.weights, self.whitening)

    def reweighted(self, weights: dict) -> ResidualNoise:
        """The same noise with new per-point weights."""
        return ResidualNoise(self.sigma, self.group_sigma, dict(weights), self.whitening)

    def with_whitening(self, whitening: dict) -> ResidualNoise:
        """The same noise with new per-point whitening (plane position -> (N_k, 2, 2))."""
        return ResidualNoise(self.sigma, self.group_sigma, self.weights, dict(whitening))

    def point_matrices(self, group, n: int):
        """Per-point (n, 2, 2) matrices combining the group's weights and whitening, or None when
        neither is set, or (n,) weights alone when only weights are set."""
        w, W = self.weights_of(group), self.whitening_of(group)
        if W is None:
            return w
        W = np.asarray(W, dtype=float)
        return W if w is None else W * np.asarray(w, dtype=float)[:, None, None]
