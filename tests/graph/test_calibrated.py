"""The calibrated model (fhgraph.graph.models.Calibrated, RotationOnly) and fhgraph.estimate with K."""

import cv2
import gtsam
import numpy as np
import pytest

import fhgraph
from fhgraph.geometry import camera_centre
from fhgraph.geometry import essential as ess
from fhgraph.geometry.frames import Frame
from fhgraph.graph.keys import Keys
from fhgraph.graph.models import Calibrated, RotationOnly, model_class
from fhgraph.graph.noise import ResidualNoise
from fhgraph.results import Status
from fhgraph.simulate import simulate
from fhgraph.testing import max_jacobian_error


def _truth(sc):
    K1, R1, t1 = ess.intrinsics_from_camera(sc.P1)
    K2, _, _ = ess.intrinsics_from_camera(sc.P2)
    R, t, b = ess.relative_pose(sc.P1, sc.P2)
    normals = {k: R1 @ pi[:3] / (pi[:3] @ R1.T @ t1 - pi[3]) * b for k, pi in sc.planes.items()}
    return K1, K2, R, t, normals


def _rotation_scene(rng, sigma=0.5, n=60):
    K = np.diag([500.0, 520.0, 1.0])
    K[:2, 2] = (10.0, -5.0)
    R = ess.nearest_rotation(np.eye(3) + 0.1 * rng.standard_normal((3, 3)))
    X = rng.uniform(-3, 3, (n, 3)) + [0, 0, 10]
    x1 = (X @ K.T)[:, :2] / X[:, 2:]
    Y = X @ R.T @ K.T
    x2 = Y[:, :2] / Y[:, 2:]
    return K, R, x1 + sigma * rng.standard_normal(x1.shape), x2 + sigma * rng.standard_normal(x2.shape)


@pytest.mark.parametrize("seed,n_planes,motion", [(0, 2, "general"), (1, 3, "general"), (2, 1, "general"),
                                                  (3, 2, "sideways")])
@pytest.mark.parametrize("method", ["joint", "separate", "linear"])
def test_noise_free_scenes_are_recovered_exactly(seed, n_planes, motion, method):
    sc = simulate(n_planes, sigma=0.0, motion=motion, rng=seed)
    K1, K2, R, t, normals = _truth(sc)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, K1=K1, K2=K2, method=method)
    assert np.abs(r.R - R).max() < 1e-9 and np.abs(r.t - t).max() < 1e-9
    assert sorted(r.n) == sorted(normals)
    for k, n in normals.items():
        assert np.abs(r.n[k] - n).max() < 1e-9
    assert np.abs(r.E - ess.skew(t) @ R).max() < 1e-9


def test_K_for_both_views_is_the_same_as_K1_K2():
    sc = simulate(2, sigma=0.5, rng=11)
    K1, K2, *_ = _truth(sc)
    assert np.allclose(K1, K2)
    a = fhgraph.estimate(sc.x1, sc.x2, sc.labels, K=K1)
    b = fhgraph.estimate(sc.x1, sc.x2, sc.labels, K1=K1, K2=K1)
    assert a == b and a.parameterization == "calibrated" and model_class("joint", "calibrated") is Calibrated


def test_model_jacobians_match_central_differences():
    sc = simulate(3, sigma=1.0, rng=4)
    K1, K2, R, t, normals = _truth(sc)
    fr = Frame.common_scale(sc.x1, sc.x2)
    x1n, x2n = fr.points(sc.x1, sc.x2)
    ids = sorted(normals)
    Hn = [fr.H_to_frame(sc.H[k]) for k in ids]
    rng = np.random.default_rng(0)
    # away from the truth, so no residual is zero
    Rp = R @ ess.nearest_rotation(np.eye(3) + 0.05 * rng.standard_normal((3, 3)))
    model, params = Calibrated.from_pose(Keys(3), Rp, t + 0.1 * rng.standard_normal(3), Hn, K1=fr.T1 @ K1,
                                         K2=fr.T2 @ K2, normals={k: normals[pid] * 1.1 for k, pid in enumerate(ids)})
    off, planes = sc.labels < 0, [sc.labels == k for k in ids]
    factors = model.data_factors(model.terms(x1n, x2n, off, planes), ResidualNoise(0.7 * fr.s))
    assert len(factors) == 1 + len(ids)
    vals = model.values(params)
    for f in factors:
        assert max_jacobian_error(f, vals) < 1e-7
    rot, rparams = RotationOnly.initialize(Keys(), None, [Hn[0]], K1=fr.T1 @ K1, K2=fr.T2 @ K2)
    (f,) = rot.data_factors(rot.terms(x1n, x2n, off, planes), ResidualNoise(fr.s))
    assert max_jacobian_error(f, rot.values(rparams)) < 1e-7
    # with_keys keeps the intrinsics
    other = model.with_keys(Keys(5))
    assert np.array_equal(other.K1, model.K1) and np.array_equal(other.K2, model.K2)


def test_F_and_H_are_compatible_and_euclidean():
    sc = simulate(3, sigma=1.0, rng=8)
    K1, K2, *_ = _truth(sc)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, K1=K1, K2=K2)
    assert r.status == Status.CONVERGED
    assert np.abs(r.F.T @ r.e2).max() < 1e-12
    Fe = ess.F_from_pose(r.R, r.t, K1, K2)
    assert np.abs(Fe / np.linalg.norm(Fe) * np.sign(Fe.ravel() @ r.F.ravel()) - r.F).max() < 1e-12
    for k, H in r.H.items():
        A = H.T @ r.F  # H^T F is antisymmetric for a compatible pair (H&Z Result 13.3)
        assert np.abs(A + A.T).max() < 1e-10 * np.abs(A).max()
        M = np.linalg.inv(K2) @ H @ K1
        s = np.linalg.svd(M, compute_uv=False)
        G = r.R + np.outer(r.t, r.n[k])
        assert np.isclose(np.linalg.svd(G, compute_uv=False)[1], 1.0, atol=1e-12)
        M = M / s[1] * np.sign(M.ravel() @ G.ravel())
        assert np.abs(M - G).max() < 1e-10


def test_initialization_agrees_with_opencv_recoverPose():
    sc = simulate(2, sigma=1.0, rng=9)
    K1, K2, *_ = _truth(sc)
    fr = Frame.common_scale(sc.x1, sc.x2)
    x1n, x2n = fr.points(sc.x1, sc.x2)
    F = fhgraph.geometry.eight_point(sc.x1, sc.x2)
    _, params = Calibrated.initialize(Keys(), fr.F_to_frame(F), [], K1=fr.T1 @ K1, K2=fr.T2 @ K2, x1=x1n, x2=x2n)
    E = ess.essential_from_F(F, K1, K2)
    _, Rc, tc, _ = cv2.recoverPose(E, sc.x1, sc.x2, K1)
    assert np.abs(params["R"] - Rc).max() < 1e-9 and np.abs(params["t"] - tc.ravel()).max() < 1e-9


def test_pure_rotation_is_reported():
    K, R, x1, x2 = _rotation_scene(np.random.default_rng(3))
    labels = np.full(len(x1), -1)
    labels[:20] = 4
    for lab in (labels, np.full(len(x1), -1)):
        r = fhgraph.estimate(x1, x2, lab, K=K, sigma=0.5)
        assert r.status == Status.ROTATION_ONLY
        assert r.t is None and r.n == {} and r.F is None and r.E is None
        assert ess.rotation_angle_deg(r.R, R) < 0.1
        assert r.covariance_pose().shape == (3, 3)
        assert r.to_dict()["t"] is None


def test_translating_scene_is_not_rotation_only():
    sc = simulate(2, sigma=1.0, rng=13)
    K1, K2, *_ = _truth(sc)
    assert fhgraph.estimate(sc.x1, sc.x2, sc.labels, K1=K1, K2=K2).status == Status.CONVERGED


@pytest.mark.parametrize("seed", [2, 5])
def test_one_plane_alone_gives_the_twofold_ambiguity(seed):
    sc = simulate(1, sigma=0.3, off_plane_points=0, points_per_plane=40, rng=seed)
    K1, K2, R, t, _ = _truth(sc)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, K1=K1, K2=K2, sigma=0.3)
    assert r.status == Status.PLANAR_AMBIGUOUS and len(r.alternatives) == 1
    alt = r.alternatives[0]
    assert r.final_cost <= alt.final_cost
    # one of the two is the truth, the other is a different pose; both put the plane in front
    errs = [ess.rotation_angle_deg(s.R, R) + ess.angle_deg(s.t, t) for s in (r, alt)]
    assert min(errs) < 3.0 and max(errs) > 10.0
    m1 = np.column_stack([sc.x1, np.ones(len(sc.x1))]) @ np.linalg.inv(K1).T
    for s in (r, alt):
        assert np.all(m1 @ s.n[0] > 0)


def test_off_plane_points_resolve_the_ambiguity():
    sc = simulate(1, sigma=0.3, off_plane_points=6, points_per_plane=40, rng=2)
    K1, K2, R, t, _ = _truth(sc)
    r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, K1=K1, K2=K2, sigma=0.3)
    assert r.status == Status.CONVERGED and r.alternatives is None
    assert ess.rotation_angle_deg(r.R, R) < 1.0 and ess.angle_deg(r.t, t) < 3.0


def test_covariance_agrees_with_a_small_monte_carlo():
    """40 draws: the NEES of the 5 pose coordinates and of each normal (expected 5 and 3; the sampling
    sd of a 40-draw mean is about 0.5 and 0.4) and the trace ratio (loose; the benchmark runs 400)."""
    sc = simulate(2, sigma=1.0, rng=21)
    K1, K2, R, t, normals = _truth(sc)
    rng = np.random.default_rng(1)
    nees_pose, nees_n = [], {k: [] for k in normals}
    r0 = fhgraph.estimate(sc.x1_true, sc.x2_true, sc.labels, K1=K1, K2=K2)  # at the truth
    P = r0.covariance_pose()
    errs = []
    for _ in range(40):
        s = sc.with_noise(1.0, rng)
        r = fhgraph.estimate(s.x1, s.x2, s.labels, K1=K1, K2=K2)
        w = gtsam.Rot3(R).localCoordinates(gtsam.Rot3(r.R))
        d = gtsam.Unit3(t).localCoordinates(gtsam.Unit3(r.t))
        e = np.concatenate([w, d])
        errs.append(e)
        nees_pose.append(e @ np.linalg.solve(P, e))
        for k in normals:
            dn = r.n[k] - normals[k]
            nees_n[k].append(dn @ np.linalg.solve(r0.covariance_normal(k), dn))
    assert 3.5 < np.mean(nees_pose) < 6.5
    for k in normals:
        assert 2.0 < np.mean(nees_n[k]) < 4.2
    ratio = np.trace(np.cov(np.array(errs).T)) / np.trace(P)
    assert 0.6 < ratio < 1.5


def test_bad_intrinsics_and_misuse_are_errors():
    sc = simulate(1, sigma=0.5, rng=0)
    K1, K2, *_ = _truth(sc)
    with pytest.raises(ValueError, match="K, K1, K2"):
        fhgraph.estimate(sc.x1, sc.x2, sc.labels, K=K1, K1=K1, K2=K2)
    with pytest.raises(ValueError, match="K1, K2: give both"):
        fhgraph.estimate(sc.x1, sc.x2, sc.labels, K1=K1)
    bad = K1.copy()
    bad[2] = (1.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="K1: expected intrinsics with last row"):
        fhgraph.estimate(sc.x1, sc.x2, sc.labels, K1=bad, K2=K2)
    with pytest.raises(ValueError, match="K2: expected shape"):
        fhgraph.estimate(sc.x1, sc.x2, sc.labels, K1=K1, K2=np.eye(2))
    # a negative diagonal (the sign freedom of an RQ decomposition, e.g. cv2.decomposeProjectionMatrix):
    # the camera frame turned by 180 degrees or mirrored; -K as a whole is the same camera
    for signs in ((-1, -1, 1), (1, -1, 1), (-1, 1, 1)):
        with pytest.raises(ValueError, match=r"K: expected positive focal lengths .* diag\(sign"):
            fhgraph.estimate(sc.x1, sc.x2, sc.labels, K=K1 @ np.diag(signs))
        with pytest.raises(ValueError, match="K2: expected positive focal lengths"):
            fhgraph.estimate(sc.x1, sc.x2, sc.labels, K1=K1, K2=K2 @ np.diag(signs))
    a = fhgraph.estimate(sc.x1, sc.x2, sc.labels, K1=K1, K2=K2)
    b = fhgraph.estimate(sc.x1, sc.x2, sc.labels, K1=-K1, K2=-K2)
    np.testing.assert_allclose(b.R, a.R, atol=1e-12)
    plain = fhgraph.estimate(sc.x1, sc.x2, sc.labels)
    assert plain.R is None and plain.E is None
    with pytest.raises(ValueError, match="covariance_pose: not a calibrated estimate"):
        plain.covariance_pose()
    with pytest.raises(ValueError, match="EpipolePrior"):
        fhgraph.estimate(sc.x1, sc.x2, sc.labels, K=K1, priors=[fhgraph.priors.EpipolePrior(np.zeros(2), np.eye(2))])
    with pytest.raises(ValueError, match="plane: expected one of"):
        fhgraph.estimate(sc.x1, sc.x2, sc.labels, K=K1).covariance_normal(7)


def test_labels_none_with_K():
    sc = simulate(2, sigma=0.5, points_per_plane=40, off_plane_points=40, rng=3)
    K1, K2, R, t, _ = _truth(sc)
    r = fhgraph.estimate(sc.x1, sc.x2, None, K1=K1, K2=K2, sigma=0.5)
    assert r.R is not None and ess.rotation_angle_deg(r.R, R) < 1.0 and ess.angle_deg(r.t, t) < 3.0
    assert len(r.labels) == len(sc.x1)


def test_labels_none_with_K_at_the_measured_noise():
    """sigma="auto" below 1 px: the last refinement (at the measured noise, planes by their flat cores)
    is the calibrated model too: F is K2^-T [t]x R K1^-1 of the R, t returned."""
    sc = simulate(2, sigma=0.3, points_per_plane=40, off_plane_points=40, rng=3)
    K1, K2, R, t, _ = _truth(sc)
    r = fhgraph.estimate(sc.x1, sc.x2, None, K1=K1, K2=K2)
    assert r.sigma < 0.5
    assert ess.rotation_angle_deg(r.R, R) < 1.0 and ess.angle_deg(r.t, t) < 3.0
    F = np.linalg.inv(K2).T @ ess.skew(r.t) @ r.R @ np.linalg.inv(K1)
    F, G = F / np.linalg.norm(F), r.F / np.linalg.norm(r.F)
    assert min(np.abs(F - G).max(), np.abs(F + G).max()) < 1e-9


@pytest.mark.parametrize("behind", [1, 3, 6])
def test_a_few_matches_behind_the_cameras_do_not_veto_the_pose(behind):
    """Points on no plane that triangulate behind the cameras although they satisfy F exactly (a scene point
    mirrored through camera 1's centre projects to the same pixel in view 1 and onto its epipolar line in view
    2: a wrong match on its epipolar line looks like that), and no other point on no plane: they vote with the
    60 plane points, and the pose is the true one (one of them used to make every solution invalid, a
    DegenerateError)."""
    sc = simulate(2, sigma=0.0, off_plane_points=0, points_per_plane=30, rng=5)
    K1, K2, R, t, _ = _truth(sc)
    C1 = camera_centre(sc.P1)
    C1 = C1[:3] / C1[3]
    Xh = np.column_stack([2 * C1 - sc.X[:behind], np.ones(behind)])  # mirrored through camera 1's centre
    y1, y2 = Xh @ sc.P1.T, Xh @ sc.P2.T
    x1 = np.vstack([sc.x1, y1[:, :2] / y1[:, 2:]])
    x2 = np.vstack([sc.x2, y2[:, :2] / y2[:, 2:]])
    labels = np.concatenate([sc.labels, np.full(behind, -1)])
    np.testing.assert_allclose(x1[-behind:], sc.x1[:behind], atol=1e-9)  # same pixels in view 1
    m1 = np.column_stack([x1[-behind:], np.ones(behind)]) @ np.linalg.inv(K1).T
    m2 = np.column_stack([x2[-behind:], np.ones(behind)]) @ np.linalg.inv(K2).T
    z1, z2 = ess.triangulate_depths(R, t, m1, m2)
    assert np.all((z1 < 0) | (z2 < 0))  # behind a camera under the true pose
    rng = np.random.default_rng(0)
    x1n, x2n = x1 + 0.3 * rng.standard_normal(x1.shape), x2 + 0.3 * rng.standard_normal(x2.shape)
    r = fhgraph.estimate(x1n, x2n, labels, K1=K1, K2=K2, sigma=0.3)
    assert r.status == Status.CONVERGED
    assert ess.rotation_angle_deg(r.R, R) < 1.0 and ess.angle_deg(r.t, t) < 3.0
