import warnings

import numpy as np
import pytest

import fhgraph
from fhgraph.metrics import epipolar_error, transfer_error
from fhgraph.simulate import simulate


@pytest.fixture(scope="module")
def contaminated():
    sc = simulate(2, sigma=1.0, points_per_plane=40, off_plane_points=40, rng=2)
    x2 = sc.x2.copy()
    rng = np.random.default_rng(0)
    bad = rng.choice(len(x2), 12, replace=False)
    x2[bad] += rng.normal(0, 30, (12, 2))
    return sc, x2


@pytest.mark.parametrize("kind,scale", [("huber", 2.0), ("cauchy", 2.0), ("tukey", 4.0)])
def test_robust_losses_resist_gross_errors(contaminated, kind, scale):
    sc, x2 = contaminated
    with pytest.warns(fhgraph.GrossOutlierWarning, match="8 of 120 labelled matches"):  # 8 of the 12 moved
        plain = fhgraph.estimate(sc.x1, x2, sc.labels)
    r = fhgraph.estimate(sc.x1, x2, sc.labels, robust=fhgraph.RobustLoss(kind, scale))
    assert epipolar_error(r.F, sc.x1_true, sc.x2_true) < 0.7 * epipolar_error(plain.F, sc.x1_true, sc.x2_true)
    he = lambda res: np.mean([transfer_error(res.H[k], sc.x1_true[sc.labels == k], sc.x2_true[sc.labels == k])
                              for k in res.H])
    assert he(r) < 0.5 * he(plain)
    assert r.robust_cost == pytest.approx(np.sum(fhgraph.RobustLoss(kind, scale).rho(r.residuals)))
    assert r.robust_cost < r.final_cost


@pytest.mark.parametrize("K", [None, np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])])
def test_tiny_sigma_is_refused_and_the_smallest_allowed_gives_finite_costs(K):
    """sigma = 1e-300 px gave a NaN initial cost and RuntimeWarnings (squared residuals in units of
    sigma overflow; found by the property test): a sigma below 1e-100 of the matches' extent is a
    ValueError naming it. Just above that floor every cost is finite and nothing but the
    GrossOutlierWarning is emitted (every residual is far beyond chi-square at such a sigma)."""
    sc = simulate(1, sigma=1.0, rng=0)
    for call in (lambda s: fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=s, K=K),
                 lambda s: fhgraph.estimate(sc.x1, sc.x2, None, sigma=s, K=K),
                 lambda s: fhgraph.estimate_homography(sc.x1, sc.x2, sigma=s)):
        for tiny in (1e-300, 5e-324, 1e-101 * 400.0):
            with pytest.raises(ValueError, match="sigma: .* is below 1e-100 of the extent"):
                call(tiny)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.simplefilter("ignore", fhgraph.GrossOutlierWarning)
        for r in (fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=1e-97, K=K),
                  fhgraph.estimate_homography(sc.x1[sc.labels == 0], sc.x2[sc.labels == 0], sigma=1e-97)):
            assert np.isfinite(r.initial_cost) and np.isfinite(r.final_cost)
            assert np.all(np.isfinite(r.cost_history))
    with pytest.warns(fhgraph.GrossOutlierWarning, match=f"{len(sc.x1)} of {len(sc.x1)} labelled matches"):
        fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=1e-97)


def test_irls_fixed_point_is_stationary_for_the_robust_cost(contaminated):
    """Perturbing the estimate along random directions does not lower sum rho(r_i) to first order."""
    sc, x2 = contaminated
    loss = fhgraph.RobustLoss("cauchy", 2.0, tolerance=1e-10, max_rounds=200)
    r = fhgraph.estimate(sc.x1, x2, sc.labels, robust=loss,
                         options={"relative_tolerance": 1e-14, "absolute_tolerance": 0.0})

    def cost(Fm, Hm):
        res = np.zeros(len(sc.x1))
        off = sc.labels < 0
        res[off] = np.sqrt(fhgraph.geometry.sampson_F(Fm, sc.x1[off], x2[off]))
        for k, Hk in Hm.items():
            m = sc.labels == k
            res[m] = np.sqrt(fhgraph.geometry.sampson_H(Hk, sc.x1[m], x2[m]))
        return np.sum(loss.rho(res))

    # a compatible perturbation: move the joint parameters through the problem's own model
    st = r._state
    pr, p = st.problem, st.params
    rng = np.random.default_rng(1)
    T1, T2 = pr.frame.T1, pr.frame.T2
    iT2 = np.linalg.inv(T2)

    def cost_params(q):
        Fn, Hn = pr.FH(q)
        return cost(T2.T @ Fn @ T1, {k: iT2 @ Hk @ T1 for k, Hk in zip(pr.plane_ids, Hn)})

    c0 = cost_params(p)
    assert c0 == pytest.approx(r.robust_cost, rel=1e-9)
    with pytest.warns(fhgraph.GrossOutlierWarning):
        plain = fhgraph.estimate(sc.x1, x2, sc.labels)._state.params  # where IRLS started (same frames)

    def slope(q, d, h=1e-6):
        a_ = {"e": q["e"], "R": q["R"] + h * d[:6], "v": [v + h * d[6 + 3 * k: 9 + 3 * k] for k, v in enumerate(q["v"])]}
        b_ = {"e": q["e"], "R": q["R"] - h * d[:6], "v": [v - h * d[6 + 3 * k: 9 + 3 * k] for k, v in enumerate(q["v"])]}
        return (cost_params(a_) - cost_params(b_)) / (2 * h)

    dirs = rng.normal(size=(6, 6 + 3 * len(p["v"])))
    at_solution = np.abs([slope(p, d) for d in dirs])
    at_start = np.abs([slope(plain, d) for d in dirs])
    assert at_solution.max() < 1e-4 * at_start.max()


def test_no_outliers_robust_equals_plain_for_tiny_residuals():
    sc = simulate(1, sigma=0.0, rng=3)
    a = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    b = fhgraph.estimate(sc.x1, sc.x2, sc.labels, robust=fhgraph.RobustLoss("huber", 1.0))
    np.testing.assert_allclose(a.F, b.F, atol=1e-10)


def test_robust_misuse():
    with pytest.raises(ValueError, match="kind: expected one of 'huber', 'cauchy', 'tukey'"):
        fhgraph.RobustLoss("l1")
    with pytest.raises(ValueError, match="scale: expected a positive number of pixels"):
        fhgraph.RobustLoss("huber", -1)
    sc = simulate(1, sigma=1.0, rng=3)
    with pytest.raises(TypeError, match="robust: expected a fhgraph.RobustLoss"):
        fhgraph.estimate(sc.x1, sc.x2, sc.labels, robust="huber")
    with pytest.raises(ValueError, match="robust: the linear method takes no robust loss"):
        fhgraph.estimate(sc.x1, sc.x2, sc.labels, method="linear", robust=fhgraph.RobustLoss())


def test_robust_refinement_starts_weighted_from_a_good_initial_F():
    """With half the matches wrong, a good warm start must not be lost to an unweighted first solve."""
    sc = simulate(0, sigma=0.5, off_plane_points=60, rng=5)
    rng = np.random.default_rng(3)
    x1 = np.vstack([sc.x1, rng.uniform(-256, 256, (60, 2))])
    x2 = np.vstack([sc.x2, rng.uniform(-256, 256, (60, 2))])
    r = fhgraph.estimate(x1, x2, -np.ones(120, int), sigma=0.5, initial={"F": sc.F},
                         robust=fhgraph.RobustLoss("cauchy", 1.0))
    assert epipolar_error(r.F, sc.x1_true, sc.x2_true) < 0.5


@pytest.mark.parametrize("kwargs,error,message", [
    ({"tolerance": "x"}, TypeError, "tolerance: expected a positive finite number, got str"),
    ({"tolerance": float("nan")}, ValueError, "tolerance: expected a positive finite number, got nan"),
    ({"tolerance": float("inf")}, ValueError, "tolerance: expected a positive finite number, got inf"),
    ({"tolerance": 0.0}, ValueError, "tolerance: expected a positive finite number, got 0.0"),
    ({"tolerance": True}, TypeError, "tolerance: expected a positive finite number, got bool"),
    ({"scale": "2"}, TypeError, "scale: expected a positive number of pixels, got str"),
    ({"scale": np.float32(-2.0)}, ValueError, "scale: expected a positive number of pixels, got -2.0$"),
    ({"max_rounds": 2.0}, TypeError, "max_rounds: expected a positive integer, got float"),
    ({"max_rounds": np.int64(0)}, ValueError, "max_rounds: expected a positive integer, got 0$"),
])
def test_robust_loss_arguments_are_checked(kwargs, error, message):
    with pytest.raises(error, match=message):
        fhgraph.RobustLoss(**kwargs)


def test_robust_loss_positional_tolerance_must_be_a_number():
    with pytest.raises(TypeError, match="tolerance: expected a positive finite number, got str"):
        fhgraph.RobustLoss("cauchy", 2.0, 5, "x")


def test_robust_loss_accepts_numpy_scalars():
    loss = fhgraph.RobustLoss("cauchy", np.float32(2.0), np.int64(5), np.float64(1e-6))
    assert loss == fhgraph.RobustLoss("cauchy", 2.0, 5, 1e-6)
    assert type(loss.scale) is float and type(loss.max_rounds) is int and type(loss.tolerance) is float
    assert repr(loss) == "RobustLoss(kind='cauchy', scale=2.0, max_rounds=5, tolerance=1e-06)"
    sc = simulate(1, sigma=1.0, rng=3)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, robust=fhgraph.RobustLoss("huber", np.float32(2.0), np.int64(3)))
    assert r.robust_cost == pytest.approx(np.sum(fhgraph.RobustLoss("huber", 2.0).rho(r.residuals)))


def test_a_loss_that_keeps_few_points_says_so():
    """Issue 14, item 4: Tukey at 2 px on 5 px noise gives most points weight 0; not "converged"."""
    sc = simulate(2, sigma=5.0, rng=1)
    loss = fhgraph.RobustLoss("tukey", 2.0)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=5.0, robust=loss)
    kept = loss.weight(r.residuals) > 0.1
    assert kept.sum() < 0.5 * len(kept)
    assert r.status is fhgraph.Status.FEW_INLIERS
    with pytest.raises(fhgraph.DegenerateError, match="^covariance: "):
        r.covariance_F()
    # at a scale above the noise the same loss keeps most points and converges
    wide = fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma=5.0, robust=fhgraph.RobustLoss("tukey", 15.0))
    assert wide.status is fhgraph.Status.CONVERGED



def test_a_degenerate_homography_at_a_match_gives_no_floating_point_warning():
    # found by benchmarks/fuzz_estimate.py: all 24 matches moved by up to 1e3 px, Tukey at 0.5 px, the full
    # form: LM linearizes where J J^T of a moved match is singular (its weight is 0); that raised
    # "divide by zero" from the Sampson Jacobian, the residuals already were silent there
    import warnings

    sc = simulate(1, sigma=1.0, points_per_plane=12, off_plane_points=12, motion="general", rng=1600)
    rng = np.random.default_rng(1600)
    x2 = sc.x2.copy()
    idx = rng.choice(len(sc.x1), 24, replace=False)
    x2[idx] += rng.uniform(-1e3, 1e3, (len(idx), 2))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        r = fhgraph.estimate(sc.x1, x2, sc.labels, sigma=3.0, parameterization="full",
                             robust=fhgraph.RobustLoss("tukey", 0.5))
    assert np.all(np.isfinite(r.F)) and np.all(np.isfinite(r.residuals))
