"""fhgraph.TwoViewResult.to_dict: strict JSON, exact round trip of every array, plane ids as strings."""

import dataclasses
import json

import numpy as np
import pytest

import fhgraph
from fhgraph.simulate import simulate


def relabelled_scene():
    """Two planes with ids 3 and 17 (not contiguous, not starting at 0)."""
    sc = simulate(2, sigma=0.5, rng=5)
    labels = np.where(sc.labels == 0, 17, np.where(sc.labels == 1, 3, -1))
    return sc, labels


def results():
    sc, labels = relabelled_scene()
    out = [fhgraph.estimate(sc.x1, sc.x2, labels, method=m) for m in ("joint", "separate", "linear")]
    out.append(fhgraph.estimate(sc.x1, sc.x2, labels, parameterization="full", sigma="estimate"))
    # automatic detection with outliers: inliers not all True
    rng = np.random.default_rng(1)
    x1 = np.vstack([sc.x1, rng.uniform(-256, 256, (15, 2))])
    x2 = np.vstack([sc.x2, rng.uniform(-256, 256, (15, 2))])
    out.append(fhgraph.estimate(x1, x2, None, sigma=0.5))
    return out


PUBLIC = [f.name for f in dataclasses.fields(fhgraph.TwoViewResult) if not f.name.startswith("_")]


@pytest.fixture(scope="module")
def all_results():
    return results()


@pytest.fixture(params=range(5), ids=["joint", "separate", "linear", "full-estimate", "auto"])
def r(request, all_results):
    return all_results[request.param]


def through_json(r):
    return json.loads(json.dumps(r.to_dict(), allow_nan=False))


def test_every_public_field_and_nothing_else(r):
    assert sorted(r.to_dict()) == sorted(PUBLIC)


def test_strict_json_of_plain_types(r):
    def plain(v):
        if isinstance(v, dict):
            return all(isinstance(k, str) and plain(x) for k, x in v.items())
        if isinstance(v, list):
            return all(plain(x) for x in v)
        return v is None or type(v) in (bool, int, float, str)

    d = r.to_dict()
    assert plain(d)
    json.dumps(d, allow_nan=False)  # raises on NaN or inf, and on any non-JSON type


def test_arrays_round_trip_exactly(r):
    d = through_json(r)
    for name in ("F", "e2", "residuals"):
        a = np.array(d[name], dtype=float)
        assert a.shape == getattr(r, name).shape
        np.testing.assert_array_equal(a, getattr(r, name))
    labels, inliers = np.array(d["labels"]), np.array(d["inliers"])
    assert labels.dtype.kind == "i" and inliers.dtype == bool
    np.testing.assert_array_equal(labels, r.labels)
    np.testing.assert_array_equal(inliers, r.inliers)
    assert d["cost_history"] == [float(c) for c in r.cost_history]
    for name in ("initial_cost", "final_cost", "prior_cost", "robust_cost", "sigma"):
        assert d[name] == getattr(r, name)
    assert d["iterations"] == r.iterations and d["method"] == r.method
    assert d["parameterization"] == r.parameterization


def test_plane_ids_are_strings_of_the_labels(r):
    d = through_json(r)
    assert sorted(d["H"]) == sorted(str(k) for k in r.H)
    for k, H in r.H.items():
        np.testing.assert_array_equal(np.array(d["H"][str(k)]), H)
    # every labelled plane id appears as a key, and the keys parse back to the ids
    assert {int(k) for k in d["H"]} == set(np.unique(np.array(d["labels"])[np.array(d["labels"]) >= 0]))


def test_given_ids_are_kept(all_results):
    for r in all_results[:4]:
        assert sorted(r.to_dict()["H"]) == ["17", "3"]


def test_status_round_trips_to_the_enum(r):
    d = through_json(r)
    assert fhgraph.Status(d["status"]) is r.status
    assert (r.status is fhgraph.Status.LINEAR) == (r.method == "linear")


def test_the_dict_is_a_copy(r):
    d = r.to_dict()
    F = r.F.copy()
    d["F"][0][0] += 1.0
    next(iter(d["H"].values()))[0][0] += 1.0
    np.testing.assert_array_equal(r.F, F)
    assert r.to_dict()["F"] == F.tolist()


def test_auto_result_has_outliers_and_they_survive(all_results):
    d = through_json(all_results[-1])
    inliers = np.array(d["inliers"])
    assert not inliers.all() and inliers.any()
    assert np.all(np.array(d["labels"])[~inliers] == -2)  # outliers: -2, on no plane: -1
