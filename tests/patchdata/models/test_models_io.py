"""Model directories: safe formats only, refusals with one clear message, lazy package import."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from sklearn.ensemble import RandomForestRegressor
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import Matern

from patchdata.models import MODEL_FORMAT_VERSION, DMP, InitiationSet, ModelFormatError
from patchdata.models.io import load_arrays, load_sklearn, save_arrays, save_sklearn


def test_npz_refuses_objects(tmp_path):
    with pytest.raises(TypeError, match="object"):
        save_arrays(tmp_path / "a.npz", bad=np.array([{"x": 1}], dtype=object))
    np.savez(tmp_path / "pickled.npz", bad=np.array([{"x": 1}], dtype=object))
    with pytest.raises(ModelFormatError, match="safely"):
        load_arrays(tmp_path / "pickled.npz")


def test_skops_loads_only_the_trusted_types(tmp_path):
    forest = RandomForestRegressor(n_estimators=2, random_state=0).fit(np.random.rand(20, 2), np.random.rand(20))
    save_sklearn(tmp_path / "f.skops", forest)
    back = load_sklearn(tmp_path / "f.skops", ["sklearn.tree._tree.Tree"])
    assert np.array_equal(back.predict(np.ones((1, 2))), forest.predict(np.ones((1, 2))))
    with pytest.raises(ModelFormatError, match="never saves"):
        load_sklearn(tmp_path / "f.skops", [])
    other = GaussianProcessRegressor(kernel=Matern()).fit(np.random.rand(5, 2), np.random.rand(5))
    save_sklearn(tmp_path / "p.skops", other)
    with pytest.raises(ModelFormatError, match="kernels.Matern"):
        load_sklearn(tmp_path / "p.skops", ["sklearn.tree._tree.Tree"])


def test_params_json_records_class_version_and_every_hyper_parameter(tmp_path):
    iset = InitiationSet(chi2_quantile=0.9, min_std=(0.1, 0.2)).fit(np.random.rand(5, 2))
    iset.save(tmp_path / "m")
    doc = json.loads((tmp_path / "m" / "params.json").read_text())
    assert doc["class"] == "InitiationSet" and doc["format_version"] == MODEL_FORMAT_VERSION
    assert set(doc["params"]) == set(InitiationSet().get_params())
    assert InitiationSet.load(tmp_path / "m").min_std == (0.1, 0.2)
    doc["params"]["surprise"] = 1
    (tmp_path / "m" / "params.json").write_text(json.dumps(doc))
    with pytest.raises(ModelFormatError, match="surprise"):
        InitiationSet.load(tmp_path / "m")
    with pytest.raises(ModelFormatError, match="not found"):
        DMP.load(tmp_path / "nothing-here")


def test_importing_the_package_does_not_import_torch():
    code = "import sys, patchdata.models as m; m.DMP; m.InitiationSet; m.FEATURE_SETS; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
