"""A short planner evaluation run once per test run and shared by the evaluator tests."""

from __future__ import annotations

import pytest

from eval.protocol import EvalConfig, cells_for, run_cells

PLANNER_CONFIG = EvalConfig(trials=(4, 9), seeds=(0,), camera_size=32)


@pytest.fixture(scope="session")
def planner_run(tmp_path_factory):
    """The planner condition on two trials, one seed, one local worker: (out, cells, episodes run).
    A test that changes it must leave it as it found it."""
    out = tmp_path_factory.mktemp("eval") / "run"
    cells = cells_for("shape-insertion-v0", False, ["planner"])
    ran = run_cells(out, cells, PLANNER_CONFIG)
    return out, cells, ran


@pytest.fixture(scope="session")
def planner_config() -> EvalConfig:
    """The config ``planner_run`` evaluated with."""
    return PLANNER_CONFIG


@pytest.fixture(scope="session")
def hybrid_bundle(refs, tmp_path_factory):
    """A ``train all`` bundle of the shared patch session: failure map, observation skill (a
    one-setting grid), initiation set; no paper skill, no VAE (about 5 CPU s). Do not modify."""
    from trainers.config import SkillJob
    from trainers.jobs import Jobs
    from trainers.train import train_all

    grid = {"n_estimators": [10], "max_features": [1.0], "min_samples_leaf": [1], "max_depth": [8]}
    out = tmp_path_factory.mktemp("bundles") / "hybrid"
    path, _ = train_all(refs, [], Jobs(skill=SkillJob(param_grid=grid)), out, progress=False, imitation=False, paper_skill=False)
    return path
