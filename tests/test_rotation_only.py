"""Calibrated estimates of a pure rotation (Status.ROTATION_ONLY): every query answers or says why."""

import numpy as np
import pytest

import fhgraph
from scenes import pure_rotation


@pytest.fixture(scope="module")
def rotation():
    return pure_rotation(np.random.default_rng(0), 60, 0.3)


def test_rotation_only_result_answers_every_query(rotation):
    x1, x2, K, R = rotation
    r = fhgraph.estimate(x1, x2, -np.ones(60, int), K=K, sigma=0.3)
    assert r.status == fhgraph.Status.ROTATION_ONLY and r.F is None and r.t is None
    assert "F and e2: none (rotation_only" in r.summary() and repr(r) == r.summary(covariance=False)
    for query in (r.covariance_F, r.covariance_e2):
        with pytest.raises(ValueError, match="this estimate has no F"):
            query()
    assert r.covariance_pose().shape == (3, 3)
    cos = (np.trace(r.R.T @ R) - 1) / 2
    assert np.degrees(np.arccos(min(1.0, cos))) < 0.2


def test_rotation_only_with_outlier_labels_keeps_them_out(rotation):
    x1, x2, K, _ = rotation
    labels = -np.ones(60, int)
    labels[:3] = -2
    x2 = x2.copy()
    x2[:3] += 40.0
    r = fhgraph.estimate(x1, x2, labels, K=K, sigma=0.3)
    assert r.status == fhgraph.Status.ROTATION_ONLY
    np.testing.assert_array_equal(r.labels, labels)
    assert not r.inliers[:3].any() and r.inliers[3:].all()
    assert np.all(r.residuals[:3] > 10) and np.median(r.residuals[3:]) < 1.0
