"""A random forest's mean prediction without scikit-learn's per-call machinery: the same numbers.

``RandomForestRegressor.predict`` validates its input, starts a joblib ``Parallel`` and calls
every tree through its own ``predict`` and a lock -- about 80 microseconds a tree for the one
row a controller asks about each control step, 2-7 ms a step for the skill's forests. With
one job scikit-learn adds the trees' predictions in the order of ``estimators_`` into a
float64 array and divides by their number; :func:`forest_mean` does exactly that on the same
float32 input, so its result is bit for bit ``forest.predict(X)``
(tests/patchdata/models/test_forest_predict.py). Anything else (another estimator, several
jobs, categorical features, non-finite input) goes to ``forest.predict``.

Usage::

    y = forest_mean(forest, X)          # == forest.predict(X)
"""

from __future__ import annotations

import numpy as np

from patchdata import speed


def forest_mean(forest, X) -> np.ndarray:
    """``forest.predict(X)`` for a fitted scikit-learn forest regressor (module docstring)."""
    from sklearn.ensemble import ExtraTreesRegressor, RandomForestRegressor

    if (
        not speed.current().fast_forest
        or type(forest) not in (RandomForestRegressor, ExtraTreesRegressor)
        or forest.n_jobs not in (None, 1)
        or getattr(forest, "is_categorical_", None) is not None
    ):
        return forest.predict(X)
    X32 = np.asarray(X, dtype=np.float32)
    if X32.ndim != 2 or X32.shape[1] != forest.n_features_in_ or not np.isfinite(X32).all():
        return forest.predict(X)  # scikit-learn's own error or missing-value handling
    single = forest.n_outputs_ == 1
    y = np.zeros((X32.shape[0],) if single else (X32.shape[0], forest.n_outputs_), dtype=np.float64)
    for tree in forest.estimators_:
        values = tree.tree_.predict(X32)
        y += values[:, 0] if single else values[:, :, 0]
    y /= len(forest.estimators_)
    return y
