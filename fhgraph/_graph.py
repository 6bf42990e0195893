"""Graph building for one view pair: variables, factors and gauge, from picklable arrays.

A :class:`PairProblem` holds the normalized points and the structure of an estimate; it builds the
``gtsam.NonlinearFactorGraph`` and ``gtsam.Values`` for a parameter set, and reads parameters back.
The solver uses it once; covariance queries rebuild the same graph at the solution.

Parameter sets (dicts of numpy arrays, normalized frame):

* joint, reduced: ``e`` (3,) unit e2, ``R`` (6,), ``v`` list of (3,) - F = [e]_x A_F, H_k = A_F - e v_k^T
* joint, full:    ``e`` (3,), ``A`` (9,), ``v`` list of (3,) (vbar_k)
* separate:       ``e``, ``R`` of an F alone (reduced form, no plane), ``h`` list of (9,) free H_k
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gtsam
import numpy as np

from . import factors as fac
from .geometry import parameterization as par
from .geometry.sampson import EpipolarTerm, HomographyTerm, HomographyTerms, plane_groups

__all__ = ["PairProblem"]


@dataclass
class PairProblem:
    x1: np.ndarray  # (N, 2) normalized
    x2: np.ndarray
    labels: np.ndarray  # (N,) -1 or plane id
    plane_ids: list  # plane ids in position order
    sigma: float  # noise sigma in the normalized frame (pixels * s)
    method: str  # "joint" | "separate" | "homography" (one free H, no F)
    parameterization: str  # "reduced" | "full"
    j: int
    gauge: dict  # parameter set the gauge priors are anchored at
    T1: np.ndarray = None  # pixel -> normalized frame of view 1 (3, 3)
    T2: np.ndarray = None
    pair: int = 0
    priors: list = field(default_factory=list)  # objects with .factors(problem) -> list of factors
    weights: dict = field(default_factory=dict)  # optional per-point sqrt weights: "off" or plane position
    model_sigmas: dict = field(default_factory=dict)  # separate only: "F" or plane position -> sigma
    _terms: dict = field(default=None, init=False, repr=False, compare=False)  # see terms()

    @property
    def keys(self) -> fac.Keys:
        return fac.Keys(self.pair)

    def model(self) -> fac.Model:
        return fac.Model(self.keys, self.parameterization if self.method == "joint" else "reduced", self.j)

    def masks(self):
        off = self.labels < 0
        return off, [self.labels == pid for pid in self.plane_ids]

    # -- graph --------------------------------------------------------------------------------
    def terms(self) -> dict:
        """The residual terms of the data factors, keyed like ``weights``: "off" (joint: the points
        on no plane, an EpipolarTerm) or "all" (separate: F on every point), and "planes" (joint: a
        list of (plane positions, HomographyTerms of those planes), see ``plane_groups``) or plane
        positions k (separate, homography: a HomographyTerm each). Built once per problem and shared
        by every graph built from it (not pickled)."""
        if self._terms is None:
            off, planes = self.masks()
            t = {}
            if self.method == "homography":
                t[0] = HomographyTerm(self.x1, self.x2)
            elif self.method == "joint":
                if off.any():
                    t["off"] = EpipolarTerm(self.x1[off], self.x2[off])
                if planes:
                    groups = plane_groups([int(m.sum()) for m in planes])
                    t["planes"] = [(ks, HomographyTerms([self.x1[planes[k]] for k in ks],
                                                        [self.x2[planes[k]] for k in ks])) for ks in groups]
            else:
                t["all"] = EpipolarTerm(self.x1, self.x2)
                for k, m in enumerate(planes):
                    t[k] = HomographyTerm(self.x1[m], self.x2[m])
            self._terms = t
        return self._terms

    def release(self) -> None:
        """Drop the cached residual terms (rebuilt on demand): a problem kept in a result holds its
        points, not the terms' maps and caches (about 20x the size of the points)."""
        self._terms = None

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_terms"] = None  # rebuilt on demand: its precomputed maps are 20x the points' size
        return state

    def data_factors(self) -> list:
        t, w, model = self.terms(), self.weights, self.model()
        if self.method == "homography":
            return [fac.free_homography_factor(self.keys.h(0), t[0], self.sigma, w.get(0))]
        n = len(self.plane_ids)
        if self.method == "joint":
            out = [fac.epipolar_factor(model, t["off"], self.sigma, w.get("off"))] if "off" in t else []
            for ks, term in t.get("planes", []):
                out += fac.homography_factors(model, term, ks, self.sigma, [w.get(k) for k in ks])
            return out
        sg = self.model_sigmas
        out = [fac.epipolar_factor(model, t["all"], sg.get("F", self.sigma), w.get("all"))]
        out += [fac.free_homography_factor(self.keys.h(k), t[k], sg.get(k, self.sigma), w.get(k)) for k in range(n)]
        return out

    def distances(self, params: dict) -> dict:
        """Per point Sampson distances (normalized frame) of each data factor's points at a parameter
        set, keyed like ``weights`` ("off" or "all", plane positions k)."""
        Fn, Hn = self.FH(params)
        out = {}
        for key, term in self.terms().items():
            if key == "planes":
                for ks, group in term:
                    r = group.residuals(np.array([Hn[k] for k in ks]))
                    d = np.hypot(r[0], r[1])
                    out.update({k: d[sl] for k, sl in zip(ks, group.slices)})
            elif key in ("off", "all"):
                out[key] = np.abs(term.residuals(Fn))
            else:
                r = term.residuals(Hn[key])
                out[key] = np.hypot(r[0], r[1])
        return out

    def gauge_factors(self, direction=None) -> list:
        g, keys = self.gauge, self.keys
        if self.method == "homography":
            return [fac.free_homography_gauge(keys.h(0), g["h"][0], self.sigma)]
        if self.method == "joint" and self.parameterization == "full":
            return [fac.full_gauge(keys, g["e"], g["A"], self.sigma)]
        if self.method == "joint":
            return [fac.reduced_gauge(keys, g["R"], g["v"], self.sigma, direction)]
        out = [fac.reduced_gauge(keys, g["R"], [], self.sigma, direction)]
        out += [fac.free_homography_gauge(keys.h(k), h, self.sigma) for k, h in enumerate(g["h"])]
        return out

    def graph(self, gauge_direction=None, with_priors: bool = True) -> gtsam.NonlinearFactorGraph:
        graph = gtsam.NonlinearFactorGraph()
        for f in self.data_factors() + self.gauge_factors(gauge_direction):
            graph.add(f)
        if with_priors:
            for p in self.priors:
                for f in p.factors(self):
                    graph.add(f)
        return graph

    # -- values -------------------------------------------------------------------------------
    def values(self, params: dict) -> gtsam.Values:
        keys = self.keys
        vals = gtsam.Values()
        if "e" in params:
            vals.insert(keys.e, gtsam.Unit3(np.asarray(params["e"], dtype=float)))
        if "A" in params:
            vals.insert(keys.A, np.asarray(params["A"], dtype=float))
        elif "R" in params:
            vals.insert(keys.R, np.asarray(params["R"], dtype=float))
        for k, v in enumerate(params.get("v", [])):
            vals.insert(keys.v(k), np.asarray(v, dtype=float))
        for k, h in enumerate(params.get("h", [])):
            vals.insert(keys.h(k), np.asarray(h, dtype=float).ravel())
        return vals

    def read(self, vals: gtsam.Values) -> dict:
        keys = self.keys
        if self.method == "homography":
            return {"h": [vals.atVector(keys.h(0))]}
        out = {"e": vals.atUnit3(keys.e).point3()}
        if self.method == "joint" and self.parameterization == "full":
            out["A"] = vals.atVector(keys.A)
        else:
            out["R"] = vals.atVector(keys.R)
        n = len(self.plane_ids)
        if self.method == "joint":
            out["v"] = [vals.atVector(keys.v(k)) for k in range(n)]
        else:
            out["h"] = [vals.atVector(keys.h(k)) for k in range(n)]
        return out

    def FH(self, params: dict):
        """(F, [H_k]) in the normalized frame for a parameter set (F is None for method "homography")."""
        if "e" not in params:
            return None, [np.asarray(h).reshape(3, 3) for h in params["h"]]
        e = np.asarray(params["e"])
        if "A" in params:
            return par.full_F(e, params["A"]), [par.full_H(e, params["A"], v) for v in params["v"]]
        F = par.reduced_F(e, params["R"], self.j)
        if "v" in params:
            return F, [par.reduced_H(e, params["R"], v, self.j) for v in params["v"]]
        return F, [np.asarray(h).reshape(3, 3) for h in params["h"]]
