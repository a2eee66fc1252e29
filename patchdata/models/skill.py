"""The model-free skill pi_MF (paper IV-E): random-forest regression from state to action.

scikit-learn's ``RandomForestRegressor`` maps the skill inputs (``[z, end-effector pose]``,
see :func:`patchdata.models.features.skill_inputs`) to the intended action, with
grid-search cross-validation (``GridSearchCV``) over the number of trees, max features,
min samples split, min samples leaf and max depth.

Decisions:

- **Grouped folds.** ``groups`` are episode ids: ``GroupKFold`` (shuffled with
  ``random_state``) keeps every frame of one demonstration on one side of each split —
  consecutive frames are near-duplicates, so ungrouped folds would score memorisation.
  The folds used are kept (``cv_test_groups_``). With fewer groups than ``cv_folds`` there
  are as many folds as groups; with a single group there is nothing to cross-validate: the
  forest is fit with the grid's first value of every parameter, ``cv_score_`` is NaN and a
  warning says so. ``fit`` without ``groups`` warns and treats every row as its own group.
- **Standardised targets** (``standardize_targets=True``): a multi-output forest splits on
  the summed squared error of all outputs, so unscaled targets let the gripper command
  (+-1) drown the translation (centimetres). The forest is fit on per-column standardised
  actions and its predictions are scaled back; constant columns (a fixed target
  orientation) keep scale 1 and are predicted exactly.
- **Score** (``cv_score_``, the grid's criterion): R^2 per action dimension, averaged over
  the dimensions that vary in the training data (a constant dimension has no R^2).
- **No nested parallelism.** ``n_jobs`` goes to the grid search; every forest runs with
  ``n_jobs=1`` (also at prediction, where a control loop asks for one row at a time).
- Weights: the refit best forest in skops format, loaded trusting only
  ``sklearn.tree._tree.Tree`` (what skops reports for a forest).

Usage::

    from patchdata.models import ForestSkill
    skill = ForestSkill().fit(X, actions, groups=episode_ids)
    skill.cv_score_, skill.best_params_
    action = skill.predict(X_now)
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.ensemble import RandomForestRegressor
from sklearn.metrics import r2_score
from sklearn.model_selection import GridSearchCV, GroupKFold
from sklearn.utils.validation import check_is_fitted, validate_data

from patchdata.models.forest_predict import forest_mean
from patchdata.models.io import load_arrays, load_sklearn, read_params, save_arrays, save_sklearn, write_params

FOREST_FILE = "forest.skops"
SCALING_FILE = "targets.npz"
TRUSTED_TYPES = ["sklearn.tree._tree.Tree"]
"""The only types outside skops' defaults that a saved forest contains."""

DEFAULT_PARAM_GRID: dict[str, list[Any]] = {
    "n_estimators": [50, 100],
    "max_features": [1.0, "sqrt"],
    "min_samples_split": [2, 5],
    "min_samples_leaf": [1, 3],
    "max_depth": [None, 12],
}
"""The grid searched when ``param_grid`` is None (32 combinations)."""


def _mean_r2(varying: np.ndarray):
    """A scorer: R^2 per output averaged over the outputs in ``varying`` (bool mask)."""

    def score(estimator: Any, X: np.ndarray, y: np.ndarray) -> float:
        pred = estimator.predict(X).reshape(len(X), -1)
        truth = np.asarray(y).reshape(len(X), -1)
        if not varying.any():
            return float(r2_score(truth, pred))
        return float(np.mean(r2_score(truth[:, varying], pred[:, varying], multioutput="raw_values")))

    return score


class ForestSkill(RegressorMixin, BaseEstimator):
    """Random-forest skill with grid-search CV over folds grouped by episode."""

    def __init__(
        self,
        param_grid: dict[str, list[Any]] | None = None,
        cv_folds: int = 3,
        random_state: int | None = 0,
        n_jobs: int = 1,
        standardize_targets: bool = True,
    ) -> None:
        self.param_grid = param_grid
        self.cv_folds = cv_folds
        self.random_state = random_state
        self.n_jobs = n_jobs
        self.standardize_targets = standardize_targets

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags

    def _grid(self) -> dict[str, list[Any]]:
        grid = DEFAULT_PARAM_GRID if self.param_grid is None else self.param_grid
        unknown = set(grid) - set(RandomForestRegressor().get_params())
        if unknown:
            raise ValueError(f"param_grid names {sorted(unknown)}, which RandomForestRegressor does not have")
        return {k: list(v) for k, v in grid.items()}

    def fit(self, X: np.ndarray, y: np.ndarray, groups: np.ndarray | None = None) -> "ForestSkill":
        """Grid-search the forest on ``X -> y`` with folds grouped by ``groups`` (episode ids)."""
        X, y = validate_data(self, X, y, multi_output=True, y_numeric=True, dtype=np.float64)
        if self.cv_folds < 2:
            raise ValueError(f"cv_folds must be >= 2, got {self.cv_folds}")
        grid = self._grid()
        self._y_1d = y.ndim == 1
        Y = y.reshape(len(y), -1).astype(float)
        self.n_outputs_ = Y.shape[1]
        std = Y.std(axis=0)
        self.varying_outputs_ = std > 0
        if self.standardize_targets:
            self.y_mean_ = Y.mean(axis=0)
            self.y_scale_ = np.where(std > 0, std, 1.0)
        else:
            self.y_mean_ = np.zeros(Y.shape[1])
            self.y_scale_ = np.ones(Y.shape[1])
        Yz = (Y - self.y_mean_) / self.y_scale_
        target = Yz[:, 0] if Yz.shape[1] == 1 else Yz
        if groups is None:
            warnings.warn(
                "ForestSkill.fit without groups: every row is its own group, so frames of one episode can sit on both sides of a fold; pass groups=episode ids",
                UserWarning,
                stacklevel=2,
            )
            groups = np.arange(len(X))
        groups = np.asarray(groups).reshape(-1)
        if groups.shape[0] != X.shape[0]:
            raise ValueError(f"groups has {groups.shape[0]} entries, X has {X.shape[0]} rows")
        n_groups = len(np.unique(groups))
        forest = RandomForestRegressor(random_state=self.random_state, n_jobs=1)
        if n_groups < 2:
            warnings.warn(
                "ForestSkill.fit with a single group (episode): no grouped cross-validation is possible; fitting the grid's first value of every parameter",
                UserWarning,
                stacklevel=2,
            )
            self.best_params_ = {k: v[0] for k, v in grid.items()}
            self.forest_ = forest.set_params(**self.best_params_).fit(X, target)
            self.cv_score_ = float("nan")
            self.cv_results_ = []
            self.cv_test_groups_ = []
            self.cv_train_groups_ = []
            return self
        splitter = GroupKFold(n_splits=min(self.cv_folds, n_groups), shuffle=True, random_state=self.random_state)
        splits = list(splitter.split(X, target, groups))
        self.cv_test_groups_ = [np.unique(groups[test]).tolist() for _, test in splits]
        self.cv_train_groups_ = [np.unique(groups[train]).tolist() for train, _ in splits]
        search = GridSearchCV(forest, grid, scoring=_mean_r2(self.varying_outputs_), cv=splits, n_jobs=self.n_jobs, refit=True, error_score="raise")
        search.fit(X, target)
        self.forest_ = search.best_estimator_
        self.best_params_ = dict(search.best_params_)
        self.cv_score_ = float(search.best_score_)
        res = search.cv_results_
        self.cv_results_ = [
            {
                "params": dict(res["params"][i]),
                "mean_test_score": float(res["mean_test_score"][i]),
                "std_test_score": float(res["std_test_score"][i]),
                "rank_test_score": int(res["rank_test_score"][i]),
                "mean_fit_time": float(res["mean_fit_time"][i]),
            }
            for i in range(len(res["params"]))
        ]
        return self

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Actions for the rows of ``X`` (in the units the forest was fit in)."""
        check_is_fitted(self)
        X = validate_data(self, X, reset=False, dtype=np.float64)
        pred = forest_mean(self.forest_, X).reshape(len(X), -1) * self.y_scale_ + self.y_mean_
        return pred[:, 0] if self._y_1d else pred

    # -- persistence ---------------------------------------------------------------------
    def save(self, directory: Path) -> None:
        """Write ``params.json``, the forest (skops) and the target scaling to ``directory``."""
        check_is_fitted(self)
        directory = Path(directory)
        fitted = {
            "n_features_in_": self.n_features_in_,
            "n_outputs_": self.n_outputs_,
            "y_1d": self._y_1d,
            "best_params_": self.best_params_,
            "cv_score_": self.cv_score_,
            "cv_results_": self.cv_results_,
            "cv_test_groups_": self.cv_test_groups_,
            "cv_train_groups_": self.cv_train_groups_,
        }
        write_params(directory, self, fitted)
        save_sklearn(directory / FOREST_FILE, self.forest_)
        save_arrays(directory / SCALING_FILE, mean=self.y_mean_, scale=self.y_scale_, varying=self.varying_outputs_)

    @classmethod
    def load(cls, directory: Path) -> "ForestSkill":
        """Load a skill written by :meth:`save`."""
        params, fitted = read_params(directory, cls)
        model = cls(**params)
        directory = Path(directory)
        model.forest_ = load_sklearn(directory / FOREST_FILE, TRUSTED_TYPES)
        arrays = load_arrays(directory / SCALING_FILE)
        model.y_mean_, model.y_scale_, model.varying_outputs_ = arrays["mean"], arrays["scale"], arrays["varying"]
        model.n_features_in_ = int(fitted["n_features_in_"])
        model.n_outputs_ = int(fitted["n_outputs_"])
        model._y_1d = bool(fitted["y_1d"])
        model.best_params_ = fitted["best_params_"]
        score = fitted["cv_score_"]
        model.cv_score_ = float("nan") if score is None else float(score)
        model.cv_results_ = fitted["cv_results_"]
        model.cv_test_groups_ = fitted["cv_test_groups_"]
        model.cv_train_groups_ = fitted["cv_train_groups_"]
        return model
