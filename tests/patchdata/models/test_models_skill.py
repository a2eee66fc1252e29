"""ForestSkill: grouped folds, learns a smooth policy, save/load, scikit-learn checks."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from sklearn.utils.estimator_checks import parametrize_with_checks

from patchdata.models import ForestSkill

SMALL_GRID = {"n_estimators": [10], "max_depth": [None, 4], "min_samples_leaf": [1, 3]}


def episodes(n_episodes: int, frames: int = 30, seed: int = 0):
    """Frames of demonstrations: the action is a smooth function of the state, plus a gripper."""
    rng = np.random.default_rng(seed)
    X, Y, G = [], [], []
    for e in range(n_episodes):
        angle = 2 * np.pi * e / n_episodes + rng.normal(scale=0.1)
        start = np.array([np.cos(angle), np.sin(angle)])
        t = np.linspace(0, 1, frames)[:, None]
        x = start * (1 - t) + rng.normal(scale=0.02, size=(frames, 2))
        dx = np.column_stack([-0.01 * x, np.zeros(frames)])
        gripper = np.where(np.linalg.norm(x, axis=1) < 0.5, 1.0, -1.0)
        quat = np.tile([1.0, 0.0, 0.0, 0.0], (frames, 1))  # a constant target orientation
        X.append(x)
        Y.append(np.column_stack([dx, quat, gripper]))
        G.append(np.full(frames, e))
    return np.vstack(X), np.vstack(Y), np.concatenate(G)


def test_folds_are_grouped_by_episode():
    # each episode has its own random action and nearly identical frames: only leakage
    # between folds could predict it
    rng = np.random.default_rng(1)
    G = np.repeat(np.arange(9), 20)
    X = rng.normal(size=(9, 3))[G] + rng.normal(scale=1e-3, size=(180, 3))
    y = rng.normal(size=(9, 2))[G]
    skill = ForestSkill(param_grid=SMALL_GRID).fit(X, y, groups=G)
    assert len(skill.cv_test_groups_) == 3
    for train, test in zip(skill.cv_train_groups_, skill.cv_test_groups_):
        assert not set(train) & set(test)
        assert set(train) | set(test) == set(range(9))
    assert skill.cv_score_ < 0.3, "held-out episodes cannot be predicted: a high score would mean leakage"
    assert len(skill.cv_results_) == 4 and {r["rank_test_score"] for r in skill.cv_results_} >= {1}


def test_learns_a_smooth_policy_and_reports_the_search():
    X, Y, G = episodes(20, frames=20)
    skill = ForestSkill(param_grid=SMALL_GRID, random_state=3).fit(X, Y, groups=G)
    assert skill.cv_score_ > 0.6
    assert set(skill.best_params_) == set(SMALL_GRID)
    assert list(skill.varying_outputs_) == [True, True, False, False, False, False, False, True]
    pred = skill.predict(X)
    assert pred.shape == Y.shape
    assert np.array_equal(pred[:, 2:7], Y[:, 2:7]), "constant dz and orientation are predicted exactly"
    assert skill.forest_.n_jobs == 1


def test_one_episode_fits_without_cv():
    X, Y, G = episodes(1)
    with pytest.warns(UserWarning, match="single group"):
        skill = ForestSkill(param_grid=SMALL_GRID).fit(X, Y, groups=G)
    assert np.isnan(skill.cv_score_)
    assert skill.best_params_ == {"n_estimators": 10, "max_depth": None, "min_samples_leaf": 1}
    assert skill.predict(X[:2]).shape == (2, 8)


def test_save_load_identical(tmp_path):
    X, Y, G = episodes(4)
    skill = ForestSkill(param_grid=SMALL_GRID).fit(X, Y, groups=G)
    skill.save(tmp_path / "skill")
    back = ForestSkill.load(tmp_path / "skill")
    probe = episodes(2, seed=5)[0]
    assert np.array_equal(back.predict(probe), skill.predict(probe))
    assert back.get_params() == skill.get_params()
    assert back.best_params_ == skill.best_params_ and back.cv_score_ == skill.cv_score_


@parametrize_with_checks([ForestSkill(param_grid={"n_estimators": [5]})])
def test_sklearn_estimator_checks(estimator, check):
    # the checks call fit(X, y) without groups: ForestSkill then warns (every row its own group)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="ForestSkill.fit without groups")
        check(estimator)
