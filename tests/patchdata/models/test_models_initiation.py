"""InitiationSet: few demonstrations, constant columns, quaternion signs, chi-square rate."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.utils.estimator_checks import parametrize_with_checks

from patchdata.models import InitiationSet, ModelFormatError


def starts(n: int, seed: int = 0) -> np.ndarray:
    """Skill start states: relative position (m), yaw (rad), contact always 1."""
    rng = np.random.default_rng(seed)
    pos = np.array([0.0, 0.05, 0.03]) + rng.normal(scale=[0.01, 0.01, 0.004], size=(n, 3))
    yaw = rng.normal(scale=0.05, size=(n, 1))
    return np.column_stack([pos, yaw, np.ones(n)])


@pytest.mark.parametrize("n", [1, 2, 20])
def test_fits_one_two_and_twenty_demonstrations(n):
    X = starts(n)
    iset = InitiationSet().fit(X)
    assert np.all(np.linalg.eigvalsh(iset.covariance_) > 0)
    assert iset.contains(iset.mean_[None, :])[0]
    far = iset.mean_ + np.array([0.5, 0.0, 0.0, 0.0, 0.0])
    assert not iset.contains(far[None, :])[0]
    no_contact = iset.mean_.copy()
    no_contact[4] = 0.0
    assert not iset.contains(no_contact[None, :])[0], "contact was 1 at every start"
    assert iset.constant_columns_[4]
    if n == 1:
        assert np.allclose(iset.covariance_, np.diag(np.full(5, 1e-3**2)))
        assert np.array_equal(iset.mean_, X[0])


def test_samples_lie_inside_at_the_chi2_rate():
    iset = InitiationSet(chi2_quantile=0.95).fit(starts(20))
    samples = iset.sample(20000, np.random.default_rng(1))
    rate = iset.contains(samples).mean()
    assert abs(rate - 0.95) < 0.01
    assert np.allclose(samples.mean(axis=0), iset.mean_, atol=3e-3)
    assert np.allclose(iset.sample(3), iset.sample(3)), "no rng: seeded by random_state"


def test_shrinkage_pulls_few_demonstrations_toward_a_diagonal():
    X = starts(3, seed=4)
    lw = InitiationSet().fit(X)
    raw = InitiationSet(shrinkage="none").fit(X)
    assert 0 < lw.shrinkage_ <= 1
    assert np.linalg.cond(lw.covariance_) < np.linalg.cond(raw.covariance_)
    with pytest.raises(ValueError, match="shrinkage"):
        InitiationSet(shrinkage="bogus").fit(X)


def test_quaternion_signs_are_canonicalised():
    rng = np.random.default_rng(0)
    base = np.array([1.0, 0.0, 0.0, 0.0])  # pointing down: w is about 0, so "w >= 0" would not do
    q = base + rng.normal(scale=0.02, size=(30, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q *= rng.choice([-1.0, 1.0], size=(30, 1))
    X = np.column_stack([rng.normal(scale=0.01, size=(30, 2)), q])
    iset = InitiationSet(quaternion_columns=(2, 3, 4, 5)).fit(X)
    assert np.all(np.diag(iset.covariance_)[2:] < 0.01)
    flipped = X.copy()
    flipped[:, 2:] *= -1
    assert np.allclose(iset.mahalanobis(X), iset.mahalanobis(flipped))
    assert iset.contains(X).mean() > 0.8
    sample = iset.sample(5, 0)
    assert np.allclose(np.linalg.norm(sample[:, 2:], axis=1), 1.0)


def test_save_load_identical(tmp_path):
    X = starts(7)
    iset = InitiationSet(min_std=(0.005, 0.005, 0.005, 0.05, 0.01), quaternion_columns=None).fit(X)
    iset.save(tmp_path / "iset")
    back = InitiationSet.load(tmp_path / "iset")
    probe = starts(50, seed=9)
    assert np.array_equal(back.mahalanobis(probe), iset.mahalanobis(probe))
    assert np.array_equal(back.sample(4, 3), iset.sample(4, 3))
    assert back.get_params() == iset.get_params()
    with pytest.raises(ModelFormatError, match="not a InitiationSet|not found"):
        InitiationSet.load(tmp_path / "missing")


@parametrize_with_checks([InitiationSet()])
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


def test_samples_are_kept_to_the_demonstrated_starts(tmp_path):
    """Starts on two sides of a slot: the Gaussian spans the gap, the support does not."""
    from patchdata.models import InitiationSet

    rng = np.random.default_rng(0)
    left = np.column_stack([rng.normal(-0.05, 0.003, (6, 1)), rng.normal(0, 0.003, (6, 2))])
    right = np.column_stack([rng.normal(0.05, 0.003, (6, 1)), rng.normal(0, 0.003, (6, 2))])
    starts = np.vstack([left, right])
    iset = InitiationSet(min_std=1e-3, support_radius=0.015).fit(starts)
    assert iset.covered(starts).all() and not iset.covered(np.zeros((1, 3)))[0]
    gen = np.random.default_rng(1)
    picks = np.array([iset.sample_covered(gen) for _ in range(20)])
    assert iset.covered(picks).all() and (np.abs(picks[:, 0]) > 0.03).all()
    iset.save(tmp_path / "i")
    assert np.array_equal(InitiationSet.load(tmp_path / "i").covered(picks), iset.covered(picks))
    assert InitiationSet(min_std=1e-3).fit(starts).covered(np.zeros((1, 3)))[0]  # no radius: any sample


def test_support_distance_is_the_distance_to_the_nearest_demonstrated_start():
    starts = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    iset = InitiationSet(min_std=1e-3, support_radius=0.015).fit(starts)
    d = iset.support_distance(np.array([[0.0, 0.03, 0.04], [0.09, 0.0, 0.0]]))
    assert np.allclose(d, [0.05, 0.01])
    assert np.array_equal(iset.covered(np.array([[0.0, 0.03, 0.04], [0.09, 0.0, 0.0]])), d <= 0.015)
    del iset.support_
    assert np.isnan(iset.support_distance(np.zeros((1, 3)))).all()
