"""fhgraph/graph/models.py, problem.py and noise.py: the two-view models by their properties.

Each model: parameters <-> values round trip; F and H from values (F_lin / H_lin) equal those from
parameters (FH); their Jacobians match central differences through each variable's retraction;
``variables`` gives the tangent layout of the values; the data factors leave exactly the model's
gauge freedoms undetermined and its gauge prior fixes them; Algorithm 1 recovers exact F and H.
"""

import pickle

import gtsam
import numpy as np
import pytest

from fhgraph.geometry import common_scale_transforms, normalize_matrix
from fhgraph.geometry.frames import Frame
from fhgraph.graph.keys import Keys
from fhgraph.graph.models import JointFull, JointReduced, Separate, SingleHomography, model_class
from fhgraph.graph.noise import ResidualNoise
from fhgraph.graph.problem import PairData, PairProblem
from fhgraph.simulate import simulate

MODELS = [JointReduced, JointFull, Separate, SingleHomography]
#: gauge freedoms of each model with e2 on the sphere (uncertainty.py documents them)
GAUGE = {JointReduced: lambda n: 1, JointFull: lambda n: 4, Separate: lambda n: 1 + n, SingleHomography: lambda n: 1}


def exact_problem(cls, seed=0, n_planes=2, noise=0.0):
    """A problem of model ``cls`` on a simulated scene in its normalized frame, at Algorithm 1's
    parameters from the true F and H (noise-free by default)."""
    sc = simulate(n_planes, sigma=max(noise, 1e-9), rng=seed)
    x1, x2 = (sc.x1_true, sc.x2_true) if noise == 0 else (sc.x1, sc.x2)
    labels = sc.labels
    if cls is SingleHomography:
        m = labels == 0
        x1, x2, labels = x1[m], x2[m], np.zeros(int(m.sum()), int)
    frame = Frame(*common_scale_transforms(x1, x2))
    ids = sorted(int(k) for k in np.unique(labels[labels >= 0]))
    Fn = frame.F_to_frame(sc.F)
    Hn = [frame.H_to_frame(sc.H[k]) for k in ids]
    model, params = cls.initialize(Keys(), Fn, Hn)
    data = PairData(*frame.points(x1, x2), labels=labels, plane_ids=ids, frame=frame)
    return PairProblem(data, model, ResidualNoise(0.01), params), params, sc, Fn, Hn


def proportional(A, B):
    a, b = normalize_matrix(A).ravel(), normalize_matrix(B).ravel()
    return min(np.abs(a - b).max(), np.abs(a + b).max())


@pytest.mark.parametrize("cls", MODELS)
def test_parameters_values_round_trip_and_both_evaluations_agree(cls):
    problem, params, *_ = exact_problem(cls)
    model = problem.model
    back = model.read(model.values(params))
    F, Hs = model.FH(params)
    F2, Hs2 = model.FH(back)
    vals = model.values(params)
    if model.has_F:
        np.testing.assert_allclose(F2, F, atol=1e-14)
        np.testing.assert_allclose(model.F_lin(vals, False)[0], F, atol=1e-14)
    else:
        assert F is None and model.F_lin(vals, True) == (None, None)
    for k, H in enumerate(Hs):
        np.testing.assert_allclose(Hs2[k], H, atol=1e-14)
        np.testing.assert_allclose(model.H_lin(vals, k, False)[0], H, atol=1e-14)


def _retracted(values, key, delta):
    out = gtsam.Values(values)
    if _is_unit3(values, key):
        out.update(key, values.atUnit3(key).retract(delta))
    else:
        out.update(key, values.atVector(key) + delta)
    return out


def _is_unit3(values, key):
    try:
        values.atUnit3(key)
        return True
    except RuntimeError:
        return False


@pytest.mark.parametrize("cls", MODELS)
def test_model_jacobians_match_central_differences(cls, rng):
    problem, params, *_ = exact_problem(cls, seed=3)
    model = problem.model
    vals = model.values(params)
    evaluations = [(model.F_keys(), model.F_dims(), lambda v: model.F_lin(v, False)[0], model.F_lin(vals, True)[1])] \
        if model.has_F else []
    for k in range(len(problem.plane_ids)):
        evaluations.append((model.H_keys(k), model.H_dims(k), lambda v, k=k: model.H_lin(v, k, False)[0],
                            model.H_lin(vals, k, True)[1]))
    eps = 1e-6
    for keys, dims, fun, Dt in evaluations:
        assert Dt.shape == (sum(dims), 9)
        i = 0
        for key, d in zip(keys, dims):
            for c in range(d):
                step = np.zeros(d)
                step[c] = eps
                num = (fun(_retracted(vals, key, step)) - fun(_retracted(vals, key, -step))).ravel() / (2 * eps)
                np.testing.assert_allclose(Dt[i + c], num, atol=1e-7)
            i += d


@pytest.mark.parametrize("cls", MODELS)
def test_variables_give_the_tangent_layout_of_the_values(cls):
    problem, params, *_ = exact_problem(cls)
    var = problem.model.variables(problem.plane_ids)
    vals = problem.model.values(params)
    assert sorted(k for _, k, _ in var) == sorted(vals.keys())
    assert sum(d for *_, d in var) == vals.dim()
    assert len({name for name, *_ in var}) == len(var)


@pytest.mark.parametrize("cls", MODELS)
@pytest.mark.parametrize("n_planes", [1, 3])
def test_data_factors_leave_exactly_the_gauge_freedoms_and_the_gauge_prior_fixes_them(cls, n_planes):
    problem, params, *_ = exact_problem(cls, seed=5, n_planes=n_planes, noise=0.5)
    vals = problem.values(params)
    data = problem.graph(with_priors=False)
    only_data = type(data)()
    for f in problem.data_factors():
        only_data.add(f)
    info = only_data.linearize(vals).hessian()[0]
    full = data.linearize(vals).hessian()[0]
    sv = np.linalg.svd(info, compute_uv=False)
    n = len(problem.plane_ids)
    null = int(np.sum(sv < 1e-9 * sv[0]))
    assert null == GAUGE[cls](n)
    sv_full = np.linalg.svd(full, compute_uv=False)
    assert sv_full[-1] > 1e-9 * sv_full[0]
    assert len(problem.gauge_factors()) >= 1


@pytest.mark.parametrize("cls", [JointReduced, JointFull])
def test_joint_models_are_compatible_for_any_parameters(cls, rng):
    model = cls(Keys(), 2, int(rng.integers(3)))
    for _ in range(5):
        params = {"e": rng.normal(size=3), "v": [rng.normal(size=3), rng.normal(size=3)]}
        params["A" if cls is JointFull else "R"] = rng.normal(size=9 if cls is JointFull else 6)
        F, Hs = model.FH(params)
        for H in Hs:
            S = H.T @ F
            assert np.abs(S + S.T).max() < 1e-14 * np.abs(S).max()


@pytest.mark.parametrize("cls", MODELS)
def test_initialization_recovers_exact_F_and_H(cls):
    problem, params, sc, Fn, Hn = exact_problem(cls, seed=7)
    F, Hs = problem.model.FH(params)
    if F is not None:
        assert proportional(F, Fn) < 1e-10
    for H, H0 in zip(Hs, Hn):
        assert proportional(H, H0) < 1e-10
    # and the residuals of the exact data vanish there
    for d in problem.distances(params).values():
        assert np.abs(d).max() < 1e-9


def test_model_class_chooses_one_class_per_model_and_rejects_others():
    assert model_class("joint", "reduced") is JointReduced
    assert model_class("joint", "full") is JointFull
    assert model_class("separate", "reduced") is Separate
    with pytest.raises(ValueError, match="no model for 'linear'"):
        model_class("linear")


def test_problem_data_share_terms_across_replace_and_do_not_pickle_them():
    problem, params, *_ = exact_problem(JointReduced)
    t = problem.terms()
    other = problem.replace(noise=problem.noise.scaled(0.5))
    assert other.terms() is t and other.data is problem.data
    blob = pickle.dumps(problem)
    back = pickle.loads(blob)
    assert not back.data._terms
    np.testing.assert_allclose(back.point_distances(params), problem.point_distances(params), atol=1e-15)
    problem.data.release()
    assert not problem.data._terms


def test_residual_noise_groups_weights_and_whitening():
    w = np.array([0.5, 1.0])
    W = np.array([np.eye(2) * 2, np.eye(2)])
    noise = ResidualNoise(2.0, {"all": 3.0}, {0: w}, {1: W})
    assert noise.sigma_of("all") == 3.0 and noise.sigma_of(0) == 2.0
    np.testing.assert_array_equal(noise.point_matrices(0, 2), w)  # weights alone stay scalars
    np.testing.assert_array_equal(noise.point_matrices(1, 2), W)
    both = ResidualNoise(2.0, weights={1: w}, whitening={1: W})
    np.testing.assert_allclose(both.point_matrices(1, 2), W * w[:, None, None])
    assert noise.point_matrices("off", 5) is None
    assert noise.scaled(4.0).sigma == 4.0 and noise.scaled(4.0).weights is noise.weights
