"""Conformance: every registered task loads, resets deterministically, renders and steps."""

from __future__ import annotations

import numpy as np
import pytest

from patchdata.tasks import make, registered
from patchdata.tasks.base import ACTION_NAMES, CAMERAS, Observation

TASK_IDS = [s.id for s in registered()]


@pytest.fixture(scope="module", params=TASK_IDS)
def task(request):
    t = make(request.param, camera_height=96, camera_width=112)
    yield t
    t.close()


def test_same_seed_gives_same_state(task):
    task.reset(trial=1, seed=7)
    first = task.simulator_state()
    perceived_first = task.observe().objects
    for _ in range(5):
        task.step(task.hold_action())
    task.reset(trial=1, seed=7)
    np.testing.assert_allclose(task.simulator_state(), first, atol=1e-9)
    for key, pose in task.observe().objects.items():
        # the systematic error repeats; only the per-reading jitter differs
        assert np.linalg.norm(pose.position - perceived_first[key].position) < 0.005


def test_different_seed_changes_perception(task):
    task.reset(trial=1, seed=1)
    a = task.observe().objects
    task.reset(trial=1, seed=2)
    b = task.observe().objects
    assert any(np.linalg.norm(a[k].position - b[k].position) > 1e-4 for k in a)


def test_renders_both_cameras_upright_size(task):
    task.reset(trial=0, seed=0)
    for camera in CAMERAS:
        image = task.render(camera)
        assert image.shape == (96, 112, 3)
        assert image.dtype == np.uint8
        assert image.std() > 5, f"{camera} image is blank"


def test_steps_and_observes(task):
    obs = task.reset(trial=0, seed=0)
    assert isinstance(obs, Observation)
    start = obs.eef_pos.copy()
    action = task.hold_action()
    action[:3] = [0.0, 0.0, 0.01]
    for _ in range(10):
        obs = task.step(action)
    assert obs.eef_pos[2] > start[2] + 0.03
    assert np.all(np.isfinite(obs.state_vector()))
    assert obs.state_vector().shape == (9,)
    with pytest.raises(ValueError, match="action must have"):
        task.step(np.zeros(len(ACTION_NAMES) - 1))


def test_trial_out_of_range(task):
    with pytest.raises(IndexError, match="out of range"):
        task.reset(trial=task.n_trials, seed=0)


def test_the_registry_names_the_objects_the_task_reports(task):
    for trial in (0, task.n_trials - 1):
        task.reset(trial=trial, seed=0)
        objects = task.spec.trial_objects(trial)
        assert objects == (task.target_key(), task.held_object())
        assert objects.target in task.observe().objects
        assert type(objects).from_metadata({"trial": str(trial), **objects.metadata()}) == objects
