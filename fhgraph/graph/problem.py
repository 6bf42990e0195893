"""A view pair's estimation problem: its points in a normalized frame, a model, a noise model and a gauge.

:class:`PairData` holds the normalized points and labels of a pair (and caches the residual terms of
each model kind, which are built once and not pickled). :class:`PairProblem` combines it with a
two-view model (:mod:`fhgraph.graph.models`), the noise of its residuals
(:mod:`fhgraph.graph.noise`), the parameter set its gauge prior is anchored at and the user's
priors; it builds the ``gtsam.NonlinearFactorGraph`` and ``gtsam.Values`` and reads parameters
back. A problem is immutable: a step that changes the noise, the weights or the model makes a new
one (``dataclasses.replace``) that shares the data and its terms.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import gtsam
import numpy as np

from ..geometry.frames import Frame
from .keys import Keys
from .models import PairModel
from .noise import ResidualNoise

__all__ = ["PairData", "PairProblem"]


@dataclass(frozen=True, eq=False)
class PairData:
    """The matches of one view pair in a normalized frame.

    Attributes:
        x1, x2: (N, 2) points of views 1 and 2 in the frame.
        labels: (N,) -1 (on no plane) or a plane id.
        plane_ids: the plane ids in position order (position k is the k-th smallest id).
        frame: the pixel -> normalized :class:`~fhgraph.geometry.frames.Frame`.
    """

    x1: np.ndarray
    x2: np.ndarray
    labels: np.ndarray
    plane_ids: list
    frame: Frame
    _terms: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def masks(self) -> tuple[np.ndarray, list]:
        """(mask of the points on no plane, [mask of the points of plane k] in position order)."""
        return self.labels < 0, [self.labels == pid for pid in self.plane_ids]

    def terms(self, model: PairModel) -> dict:
        """The residual terms of ``model``'s data factors (built at the first call per model kind)."""
        kind = type(model)
        if kind not in self._terms:
            off, planes = self.masks()
            self._terms[kind] = model.terms(self.x1, self.x2, off, planes)
        return self._terms[kind]

    def release(self) -> None:
        """Drop the cached residual terms (rebuilt on demand): data kept in a result hold their
        points, not the terms' maps and caches (about 20x the size of the points)."""
        self._terms.clear()

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_terms"] = {}  # rebuilt on demand: its precomputed maps are 20x the points' size
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)


@dataclass(frozen=True, eq=False)
class PairProblem:
    """What one solve needs: data, model, noise, gauge anchor and priors (immutable)."""

    data: PairData
    model: PairModel
    noise: ResidualNoise
    gauge: dict
    priors: tuple = ()

    # -- shortcuts used by priors, links and results -----------------------------------------------
    @property
    def keys(self) -> Keys:
        return self.model.keys

    @property
    def frame(self) -> Frame:
        return self.data.frame

    @property
    def plane_ids(self) -> list:
        return self.data.plane_ids

    def replace(self, **changes) -> PairProblem:
        """A new problem with some fields changed (the data and its terms shared)."""
        return dataclasses.replace(self, **changes)

    def on_pair(self, pair: int) -> PairProblem:
        """The same problem on the keys of pair index ``pair`` (a linked graph)."""
        return self.replace(model=self.model.with_keys(Keys(pair)))

    # -- graph -----------------------------------------------------------------------------------
    def terms(self) -> dict:
        return self.data.terms(self.model)

    def data_factors(self) -> list:
        return self.model.data_factors(self.terms(), self.noise)

    def gauge_factors(self, direction=None) -> list:
        return self.model.gauge_factors(self.gauge, self.noise.sigma, direction)

    def prior_factors(self) -> list:
        return [f for p in self.priors for f in p.factors(self)]

    def graph(self, gauge_direction=None, with_priors: bool = True) -> gtsam.NonlinearFactorGraph:
        graph = gtsam.NonlinearFactorGraph()
        for f in self.data_factors() + self.gauge_factors(gauge_direction):
            graph.add(f)
        if with_priors:
            for f in self.prior_factors():
                graph.add(f)
        return graph

    # -- values ------------------------------------------------------------------------------------
    def values(self, params: dict) -> gtsam.Values:
        return self.model.values(params)

    def read(self, values: gtsam.Values) -> dict:
        return self.model.read(values)

    def FH(self, params: dict):
        """(F, [H_k]) in the normalized frame (F None for a model without F)."""
        return self.model.FH(params)

    def distances(self, params: dict, whitened: bool = False) -> dict:
        """Per residual group, the (N_g,) Sampson distances (normalized frame) at a parameter set;
        with ``whitened``, those of the plane groups after their noise's per-point whitening."""
        d = self.model.distances(self.terms(), params)
        if whitened and self.noise.whitening:
            for k, r in self.model.plane_residuals(self.terms(), params).items():
                W = self.noise.whitening_of(k)
                if W is not None:
                    d[k] = np.linalg.norm(np.einsum("iab,bi->ia", W, r), axis=1)
        return d

    def point_distances(self, params: dict) -> np.ndarray:
        """Per point (N,), in the normalized frame, the Sampson distance of the term it contributes
        to the cost (16): F's (14) for a point on no plane, its plane's (15) otherwise."""
        d = self.distances(params)
        off, planes = self.data.masks()
        res = np.empty(len(off))
        if "off" in d:
            res[off] = d["off"]
        elif "all" in d:
            res[off] = d["all"][off]
        for k, m in enumerate(planes):
            res[m] = d[k]
        return res
