import json
import pickle

import gtsam
import numpy as np
import pytest

import fhgraph
from fhgraph.geometry import sampson_F, sampson_H
from fhgraph.metrics import compatibility, epipolar_error, transfer_error
from fhgraph.simulate import simulate

METHODS = [("joint", "reduced"), ("joint", "full"), ("separate", "reduced"), ("linear", "reduced")]


def h_errors(r, sc):
    return [transfer_error(r.H[k], sc.x1_true[sc.labels == k], sc.x2_true[sc.labels == k]) for k in r.H]


@pytest.mark.parametrize("motion", ["general", "sideways"])
@pytest.mark.parametrize("n_planes", [1, 2, 3, 4])
@pytest.mark.parametrize("method,parameterization", METHODS)
def test_noise_free_scenes_are_recovered_exactly(motion, n_planes, method, parameterization):
    sc = simulate(n_planes, sigma=0.0, motion=motion, rng=100 + n_planes)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=method, parameterization=parameterization)
    assert epipolar_error(r.F, sc.x1_true, sc.x2_true) < 1e-8
    assert max(h_errors(r, sc)) < 1e-8
    assert sorted(r.H) == list(range(n_planes))


def test_joint_is_compatible_to_machine_precision_and_separate_is_not():
    sc = simulate(3, sigma=1.0, rng=11)
    rj = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    rs = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method="separate")
    assert max(compatibility(H, rj.F) for H in rj.H.values()) < 1e-10
    assert min(compatibility(H, rs.F) for H in rs.H.values()) > 1e-4


def test_output_conventions():
    sc = simulate(2, sigma=1.0, rng=12)
    r = fhgraph.estimate(sc.x1.astype(np.float32)[:, None, :], sc.x2[:, None, :], sc.labels.astype(float))
    for M in [r.F, *r.H.values()]:
        assert np.linalg.norm(M) == pytest.approx(1.0)
        assert M.ravel()[np.argmax(np.abs(M))] > 0
    assert np.linalg.norm(r.e2) == pytest.approx(1.0)
    np.testing.assert_allclose(r.F.T @ r.e2, 0, atol=1e-12)
    assert r.inliers.all() and r.residuals.shape == (len(sc.x1),)
    assert r.status == fhgraph.Status.CONVERGED


def test_final_cost_is_an_independent_evaluation_of_16():
    sc = simulate(2, sigma=1.0, rng=13)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    off = sc.labels < 0
    cost = sampson_F(r.F, sc.x1[off], sc.x2[off]).sum()
    for k, H in r.H.items():
        m = sc.labels == k
        cost += sampson_H(H, sc.x1[m], sc.x2[m]).sum()
    assert r.final_cost == pytest.approx(cost, rel=1e-10)
    assert np.sum(r.residuals**2) == pytest.approx(cost, rel=1e-10)
    assert r.final_cost < r.initial_cost
    assert r.cost_history[-1] == pytest.approx(r.final_cost, rel=1e-8)
    assert all(b <= a * (1 + 1e-12) for a, b in zip(r.cost_history, r.cost_history[1:]))


def _pixel_cost(r, params, x1, x2):
    """Cost (16) in pixels for a parameter set: an evaluation outside the solver's code path."""
    st = r._state
    Fn, Hn = st.problem.FH(params)
    T1, T2 = st.problem.frame.T1, st.problem.frame.T2
    F = T2.T @ Fn @ T1
    off = r.labels < 0
    c = sampson_F(F, x1[off], x2[off]).sum()
    for k, H in zip(st.problem.plane_ids, Hn):
        m = r.labels == k
        c += sampson_H(np.linalg.inv(T2) @ H @ T1, x1[m], x2[m]).sum()
    return c


def _gradient(r, params, x1, x2, eps=1e-6):
    """Central-difference gradient of (16) in the tangent space (Unit3 basis for e2)."""
    g = []
    u = gtsam.Unit3(params["e"])
    for d in eps * np.eye(2):
        p1, p2 = dict(params), dict(params)
        p1["e"], p2["e"] = u.retract(d).point3(), u.retract(-d).point3()
        g.append((_pixel_cost(r, p1, x1, x2) - _pixel_cost(r, p2, x1, x2)) / (2 * eps))
    for name in ("R", "A"):
        if name in params:
            for d in eps * np.eye(len(params[name])):
                p1, p2 = dict(params), dict(params)
                p1[name], p2[name] = params[name] + d, params[name] - d
                g.append((_pixel_cost(r, p1, x1, x2) - _pixel_cost(r, p2, x1, x2)) / (2 * eps))
    for k in range(len(params["v"])):
        for d in eps * np.eye(3):
            p1, p2 = dict(params), dict(params)
            p1["v"], p2["v"] = list(params["v"]), list(params["v"])
            p1["v"][k], p2["v"][k] = params["v"][k] + d, params["v"][k] - d
            g.append((_pixel_cost(r, p1, x1, x2) - _pixel_cost(r, p2, x1, x2)) / (2 * eps))
    return np.array(g)


@pytest.mark.parametrize("parameterization", ["reduced", "full"])
def test_joint_result_is_a_real_minimum_of_16(parameterization):
    sc = simulate(3, sigma=1.0, rng=14)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, parameterization=parameterization)
    x = sc.x1, sc.x2
    assert _pixel_cost(r, r._state.params, *x) == pytest.approx(r.final_cost, rel=1e-10)
    g_final = np.linalg.norm(_gradient(r, r._state.params, *x))
    g_init = np.linalg.norm(_gradient(r, r._state.problem.gauge, *x))
    assert g_final < 1e-6 * g_init
    # no worse than LM started from the true parameters
    rt = fhgraph.estimate(sc.x1, sc.x2, sc.labels, parameterization=parameterization,
                          initial={"F": sc.F, "H": sc.H})
    assert r.final_cost <= rt.final_cost * (1 + 1e-9)


def test_reduced_and_full_reach_the_same_estimate():
    sc = simulate(2, sigma=1.5, rng=15)
    a = fhgraph.estimate(sc.x1, sc.x2, sc.labels, parameterization="reduced")
    b = fhgraph.estimate(sc.x1, sc.x2, sc.labels, parameterization="full")
    np.testing.assert_allclose(a.F, b.F, atol=1e-7)
    for k in a.H:
        np.testing.assert_allclose(a.H[k], b.H[k], atol=1e-7)
    assert a.final_cost == pytest.approx(b.final_cost, rel=1e-8)


def test_plane_ids_need_not_be_contiguous():
    sc = simulate(2, sigma=1.0, rng=16)
    labels = np.where(sc.labels == 0, 7, np.where(sc.labels == 1, 42, -1))
    a = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    b = fhgraph.estimate(sc.x1, sc.x2, labels)
    assert sorted(b.H) == [7, 42]
    np.testing.assert_allclose(a.H[0], b.H[7], atol=1e-10)
    np.testing.assert_allclose(a.F, b.F, atol=1e-10)


def test_joint_beats_separate_on_H_in_a_small_monte_carlo():
    """The paper's main claim, small: median H error (17) over 40 scenes of 3 planes, sigma 1."""
    ej, es, el = [], [], []
    for t in range(40):
        sc = simulate(3, sigma=1.0, rng=500 + t)
        for out, m in ((ej, "joint"), (es, "separate"), (el, "linear")):
            out.append(np.mean(h_errors(fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=m), sc)))
    assert np.median(ej) < 0.9 * np.median(es)
    assert np.median(ej) < 0.9 * np.median(el)


def test_warm_start_from_a_previous_result_converges_immediately():
    sc = simulate(2, sigma=1.0, rng=17)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    r2 = fhgraph.estimate(sc.x1, sc.x2, sc.labels, initial=r)
    assert r2.iterations <= 2
    assert r2.final_cost == pytest.approx(r.final_cost, rel=1e-9)


def test_result_pickles_and_serializes():
    sc = simulate(1, sigma=1.0, rng=18)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    r2 = pickle.loads(pickle.dumps(r))
    np.testing.assert_array_equal(r2.F, r.F)
    d = json.loads(json.dumps(r.to_dict()))
    assert d["status"] == "converged" and set(d["H"]) == {"0"}
    np.testing.assert_allclose(d["F"], r.F)


def test_results_keep_points_not_residual_terms():
    """The residual terms (precomputed maps, about 20x the points) serve the solve; a result, also
    after a covariance query and after pickling, keeps only the points, so many small results stay
    small (a pickled result of 80 matches is about 6 kB)."""
    sc = simulate(3, sigma=1.0, rng=18)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    data = r._state.problem.data
    assert not data._terms
    r.covariance_F()
    assert not data._terms
    blob = pickle.dumps(r)
    assert len(blob) < 20_000
    r2 = pickle.loads(blob)
    np.testing.assert_allclose(r2.covariance_F(), r.covariance_F(), rtol=1e-10, atol=1e-14)
    m = sc.labels == 0
    h = fhgraph.estimate_homography(sc.x1[m], sc.x2[m])
    assert not h._state.problem.data._terms


def test_planes_evaluated_together_or_one_by_one_give_one_estimate(monkeypatch):
    """Planes are stacked into one evaluation up to STACK_MAX_POINTS points in all and evaluated
    one by one above: both give the same estimate (iterates, costs) to rounding."""
    from fhgraph.geometry import sampson

    sc = simulate(4, sigma=1.5, rng=21)
    together = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    for limit in (1, 45):  # every plane alone; pairs of planes (20 points each)
        monkeypatch.setattr(sampson, "STACK_MAX_POINTS", limit)
        groups = sampson.plane_groups([20, 20, 20, 20])
        assert groups == ([[0], [1], [2], [3]] if limit == 1 else [[0, 1], [2, 3]])
        r = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
        assert r.iterations == together.iterations
        np.testing.assert_allclose(r.cost_history, together.cost_history, rtol=1e-12)
        np.testing.assert_allclose(r.residuals, together.residuals, rtol=1e-9, atol=1e-12)
        for k in r.H:
            np.testing.assert_allclose(r.H[k], together.H[k], atol=1e-12)
        np.testing.assert_allclose(r.F, together.F, atol=1e-12)


def test_max_iterations_status():
    sc = simulate(3, sigma=2.0, rng=19)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, options={"max_iterations": 1, "relative_tolerance": 0.0,
                                                           "absolute_tolerance": 0.0})
    assert r.status == fhgraph.Status.MAX_ITERATIONS and r.iterations == 1


# -- degenerate data -----------------------------------------------------------------------------

def test_one_plane_plus_two_points_determines_F():
    sc = simulate(1, sigma=0.0, off_plane_points=2, rng=20)
    for method in ("joint", "separate"):
        r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method=method)
        assert epipolar_error(r.F, sc.x1_true, sc.x2_true) < 1e-8


def test_two_planes_and_no_point_off_them_determine_F():
    sc = simulate(2, sigma=0.0, off_plane_points=0, rng=21)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    assert epipolar_error(r.F, sc.x1_true, sc.x2_true) < 1e-8


def test_all_points_on_one_plane_is_degenerate():
    sc = simulate(1, sigma=1.0, off_plane_points=1, rng=22)
    msg = ("all points but 1 lie on plane 0: F is not determined (it needs at least 2 points off the plane, "
           "or a second plane); the homography still is: use fhgraph.estimate_homography(x1, x2) for it alone")
    with pytest.raises(fhgraph.DegenerateError) as info:
        fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    assert str(info.value) == msg


def test_collinear_plane_is_degenerate():
    sc = simulate(1, sigma=0.0, rng=23)
    x1, x2 = sc.x1.copy(), sc.x2.copy()
    m = sc.labels == 0
    t = np.linspace(0, 1, m.sum())[:, None]
    x1[m] = [10.0, 20.0] + t * [100.0, 50.0]
    with pytest.raises(fhgraph.DegenerateError, match=r"plane 0: its 20 points are \(nearly\) collinear in view 1"):
        fhgraph.estimate(x1, x2, sc.labels)


# -- misuse --------------------------------------------------------------------------------------

@pytest.fixture
def scene():
    return simulate(1, sigma=1.0, rng=30)


def test_nan_input(scene):
    x1 = scene.x1.copy()
    x1[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"x1: expected finite coordinates, got NaN or inf in rows \[3\]"):
        fhgraph.estimate(x1, scene.x2, scene.labels)


@pytest.mark.parametrize("bad,match", [
    (np.zeros((40, 3)), r"x2: expected shape \(N, 2\) or \(N, 1, 2\), got \(40, 3\)"),
    (np.zeros((39, 2)), "x1 and x2: expected the same number of points, got 40 and 39"),
])
def test_shapes(scene, bad, match):
    with pytest.raises(ValueError, match=match):
        fhgraph.estimate(scene.x1, bad, scene.labels)


def test_empty_input():
    with pytest.raises(ValueError, match="expected at least one point match"):
        fhgraph.estimate(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))


def test_wrong_types(scene):
    with pytest.raises(TypeError, match="x1: expected an"):
        fhgraph.estimate("points", scene.x2, scene.labels)
    with pytest.raises(TypeError, match="sigma: expected a positive number of pixels"):
        fhgraph.estimate(scene.x1, scene.x2, scene.labels, sigma=[1.0])


@pytest.mark.parametrize("labels,match", [
    (np.zeros(39), r"labels: expected shape \(40,\)"),
    (np.full(40, -3), r"labels: expected -1 \(no plane\), -2 \(outlier\) or plane ids >= 0, got \[-3\]"),
    (np.full(40, 0.5), "labels: expected integral values"),
])
def test_bad_labels(scene, labels, match):
    with pytest.raises(ValueError, match=match):
        fhgraph.estimate(scene.x1, scene.x2, labels)


def test_detection_options_need_labels_none(scene):
    with pytest.raises(ValueError, match="detection: only used with labels=None"):
        fhgraph.estimate(scene.x1, scene.x2, scene.labels, detection={"assignment": "gric"})


def test_unknown_method_option_and_parameterization(scene):
    with pytest.raises(ValueError, match="method: expected one of 'joint', 'separate', 'linear', got 'simu'"):
        fhgraph.estimate(scene.x1, scene.x2, scene.labels, method="simu")
    with pytest.raises(ValueError, match="parameterization: expected one of 'reduced', 'full'"):
        fhgraph.estimate(scene.x1, scene.x2, scene.labels, parameterization="minimal")
    with pytest.raises(ValueError, match=r"options: unknown option name\(s\) \['max_iter'\]"):
        fhgraph.estimate(scene.x1, scene.x2, scene.labels, options={"max_iter": 5})
    with pytest.raises(ValueError, match="sigma: expected a positive finite number of pixels, got -1"):
        fhgraph.estimate(scene.x1, scene.x2, scene.labels, sigma=-1)


def test_too_few_points():
    sc = simulate(0, sigma=1.0, off_plane_points=7, rng=31)
    with pytest.raises(ValueError, match="7 point\\(s\\) on no plane; F needs at least 8 points"):
        fhgraph.estimate(sc.x1, sc.x2, sc.labels)


def test_small_plane_is_named(scene):
    labels = scene.labels.copy()
    labels[20:23] = 5
    with pytest.raises(ValueError, match="labels: plane 5 has 3 point\\(s\\); a plane needs at least 4 points"):
        fhgraph.estimate(scene.x1, scene.x2, labels)


def test_bad_initial(scene):
    with pytest.raises(ValueError, match=r"initial: unknown key\(s\) \['E'\]"):
        fhgraph.estimate(scene.x1, scene.x2, scene.labels, initial={"E": np.eye(3)})
    with pytest.raises(ValueError, match=r"initial\['F'\]: expected shape \(3, 3\)"):
        fhgraph.estimate(scene.x1, scene.x2, scene.labels, initial={"F": np.eye(2)})
    with pytest.raises(ValueError, match="initial\\['H'\\]: plane 3 is not among the labelled planes"):
        fhgraph.estimate(scene.x1, scene.x2, scene.labels, initial={"H": {3: np.eye(3)}})


def test_estimate_homography_alone_matches_the_separate_H():
    sc = simulate(1, sigma=1.0, rng=40)
    m = sc.labels == 0
    h = fhgraph.estimate_homography(sc.x1[m], sc.x2[m])
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, method="separate")
    np.testing.assert_allclose(h.H, r.H[0], atol=1e-9)
    np.testing.assert_allclose(h.covariance_H(), r.covariance_H(0), rtol=1e-5, atol=1e-12)
    assert h.final_cost <= h.initial_cost
    exact = simulate(1, sigma=0.0, rng=40)
    he = fhgraph.estimate_homography(exact.x1[m], exact.x2[m])
    assert transfer_error(he.H, exact.x1_true[m], exact.x2_true[m]) < 1e-9


def test_estimate_homography_misuse():
    with pytest.raises(ValueError, match="a homography needs at least 4 point matches, got 3"):
        fhgraph.estimate_homography(np.eye(3)[:, :2], np.eye(3)[:, :2])
    x = np.column_stack([np.arange(6.0), 2 * np.arange(6.0)])
    with pytest.raises(fhgraph.DegenerateError, match="collinear in view 1"):
        fhgraph.estimate_homography(x, x + [[0, 0], [1, 0], [0, 1], [2, 2], [1, 3], [0, 0]])


def test_solver_options_validation():
    assert fhgraph.SolverOptions(max_iterations=np.int64(5)).max_iterations == 5
    with pytest.raises(ValueError, match="max_iterations: expected an integer in 1 .. 2\\*\\*31 - 1"):
        fhgraph.SolverOptions(max_iterations=2**31)
    with pytest.raises(ValueError, match="lambda_initial: expected a finite non-negative number"):
        fhgraph.SolverOptions(lambda_initial=float("inf"))
    with pytest.raises(TypeError, match="diagonal_damping: expected True or False"):
        fhgraph.SolverOptions(diagonal_damping="yes")


def test_slow_solve_is_restarted_and_both_forms_reach_one_minimum():
    """A 3-plane scene with its epipole near infinity at sigma 2.5 (one of 8000 simulated): LM crawled
    along a curved valley and stopped at 812.049 (reduced, 2362 iterations) and 809.554 px^2 (full,
    16221); restarted from where a slow run ends, both reach 808.572."""
    sc = simulate(3, sigma=2.5, rng=np.random.default_rng([1, 3, 4, 226, 0]))
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=2.5)
    f = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=2.5, parameterization="full")
    assert r.status == fhgraph.Status.CONVERGED and f.status == fhgraph.Status.CONVERGED
    assert r.final_cost == pytest.approx(f.final_cost, rel=1e-8)
    again = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=2.5, initial=r)  # a real minimum: nothing to gain
    assert again.final_cost >= r.final_cost * (1 - 1e-9)
    assert r.iterations <= 300
