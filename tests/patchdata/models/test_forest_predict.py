"""The forest's mean computed directly is scikit-learn's prediction, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.ensemble import ExtraTreesRegressor, RandomForestRegressor

from patchdata.models.forest_predict import forest_mean


@pytest.mark.parametrize("cls", [RandomForestRegressor, ExtraTreesRegressor])
@pytest.mark.parametrize("outputs", [1, 4])
def test_forest_mean_is_predict(cls, outputs):
    rng = np.random.default_rng(0)
    X = rng.normal(size=(300, 9))
    y = X[:, :outputs] ** 2 + rng.normal(0, 0.1, (300, outputs))
    forest = cls(n_estimators=30, max_features=0.5, random_state=0).fit(X, y[:, 0] if outputs == 1 else y)
    for rows in (X[:1], rng.normal(size=(1, 9)), rng.normal(size=(17, 9))):
        assert np.array_equal(forest_mean(forest, rows), forest.predict(rows))
    missing = np.full((1, 9), np.nan)  # scikit-learn's own missing-value handling
    assert np.array_equal(forest_mean(forest, missing), forest.predict(missing), equal_nan=True)
