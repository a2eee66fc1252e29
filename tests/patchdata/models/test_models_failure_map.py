"""FailureMap: exact and sparse GP near the Bayes AUC, plan rows flagged, save/load, checks."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sklearn.metrics import roc_auc_score
from sklearn.utils.estimator_checks import parametrize_with_checks

from patchdata.models import DMP, FailureMap, ModelFormatError

CENTRE = np.array([0.3, -0.2])
RADIUS = 0.45


def failure_probability(X: np.ndarray) -> np.ndarray:
    """P(unexpected | s): high inside a disc in the first two dimensions, low outside."""
    dist = np.linalg.norm(X[:, :2] - CENTRE, axis=1)
    return 0.03 + 0.92 / (1.0 + np.exp(-(RADIUS - dist) / 0.05))


def problem(n: int, d: int, seed: int):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, size=(n, d))
    p = failure_probability(X)
    return X, (rng.random(n) < p).astype(float), p


def sparse_map(**kw) -> FailureMap:
    return FailureMap(method="sparse", n_inducing=64, batch_size=512, min_steps=150, progress=False, **kw)


@pytest.fixture(scope="module")
def exact_2d():
    X, y, _ = problem(400, 2, seed=0)
    return FailureMap(method="exact").fit(X, y)


@pytest.fixture(scope="module")
def sparse_6d():
    X, y, _ = problem(3000, 6, seed=0)
    return sparse_map(exact_max_points=1000).set_params(method="auto").fit(X, y)


def test_exact_gp_reaches_the_bayes_auc(exact_2d):
    X, y, p = problem(4000, 2, seed=1)
    bayes = roc_auc_score(y, p)
    assert exact_2d.method_ == "exact"
    assert exact_2d.score(X, y) >= bayes - 0.03
    assert len(exact_2d.kernel_.k1.k2.length_scale) == 2, "one length scale per dimension"


def test_sparse_gp_reaches_the_bayes_auc(sparse_6d):
    X, y, p = problem(4000, 6, seed=1)
    bayes = roc_auc_score(y, p)
    assert sparse_6d.method_ == "sparse", "auto: above exact_max_points"
    assert sparse_6d.dtype_ == "float32"
    assert sparse_6d.score(X, y) >= bayes - 0.03
    assert sparse_6d.loss_curve_[-1] < sparse_6d.loss_curve_[0]
    # ARD: the four irrelevant dimensions get longer length scales than the two that matter
    ls = sparse_6d.svgp_.covar_module.base_kernel.lengthscale.detach().numpy().ravel()
    assert ls[:2].max() < ls[2:].min()


@pytest.mark.parametrize("which", ["exact_2d", "sparse_6d"])
def test_a_plan_through_the_failure_region_is_flagged_at_the_right_rows(which, request):
    fmap = request.getfixturevalue(which)
    d = fmap.n_features_in_
    xs = np.linspace(-1.0, 1.0, 41)
    plan = np.zeros((41, d))
    plan[:, 0] = xs
    plan[:, 1] = CENTRE[1]
    flagged = fmap.predict_failure(plan)
    dist = np.abs(xs - CENTRE[0])
    assert flagged[dist < 0.25].all()
    assert not flagged[dist > 0.6].any()
    mean, std = fmap.predict(plan, return_std=True)
    assert mean.min() >= 0.0 and mean.max() <= 1.0
    assert (std > 0).all() and std.shape == (41,)
    assert np.array_equal(flagged, fmap.predict(plan) >= fmap.threshold)


def test_bernoulli_likelihood_gives_probabilities():
    X, y, p = problem(1500, 2, seed=2)
    fmap = sparse_map(likelihood="bernoulli").fit(X, y)
    Xt, yt, pt = problem(3000, 2, seed=3)
    assert fmap.score(Xt, yt) >= roc_auc_score(yt, pt) - 0.03
    mean, std = fmap.predict(Xt, return_std=True)
    assert np.allclose(std, np.sqrt(mean * (1 - mean)))


@pytest.mark.parametrize("which", ["exact_2d", "sparse_6d"])
def test_save_load_identical(which, request, tmp_path):
    fmap = request.getfixturevalue(which)
    fmap.save(tmp_path / "fmap")
    back = FailureMap.load(tmp_path / "fmap")
    X, _, _ = problem(500, fmap.n_features_in_, seed=4)
    m1, s1 = fmap.predict(X, return_std=True)
    m2, s2 = back.predict(X, return_std=True)
    assert np.array_equal(m1, m2) and np.array_equal(s1, s2)
    assert back.get_params() == fmap.get_params()
    assert back.method_ == fmap.method_


def test_load_refuses_other_versions_and_classes(exact_2d, tmp_path):
    exact_2d.save(tmp_path / "fmap")
    with pytest.raises(ModelFormatError, match="holds a 'FailureMap', not a DMP"):
        DMP.load(tmp_path / "fmap")
    doc = json.loads((tmp_path / "fmap" / "params.json").read_text())
    doc["format_version"] = 99
    (tmp_path / "fmap" / "params.json").write_text(json.dumps(doc))
    with pytest.raises(ModelFormatError, match="format version 99"):
        FailureMap.load(tmp_path / "fmap")
    (tmp_path / "fmap" / "params.json").write_text("{not json")
    with pytest.raises(ModelFormatError, match="damaged"):
        FailureMap.load(tmp_path / "fmap")


def test_score_needs_both_classes(exact_2d):
    X, _, _ = problem(10, 2, seed=5)
    with pytest.raises(ValueError, match="both classes"):
        exact_2d.score(X, np.zeros(10))


# score() is ROC AUC, defined for binary labels only; this check scores 3-class targets.
EXPECTED_FAILURES = {"check_fit_score_takes_y": "score is ROC AUC: binary labels only, the check passes 3 classes"}


@parametrize_with_checks([FailureMap(method="exact")], expected_failed_checks=lambda est: EXPECTED_FAILURES)
def test_sklearn_estimator_checks_exact(estimator, check):
    check(estimator)


@parametrize_with_checks(
    [FailureMap(method="sparse", n_inducing=16, min_steps=5, batch_size=64, progress=False)], expected_failed_checks=lambda est: EXPECTED_FAILURES
)
def test_sklearn_estimator_checks_sparse(estimator, check):
    check(estimator)
