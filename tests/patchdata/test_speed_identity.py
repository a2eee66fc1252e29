"""The exact speed-ups keep episodes identical: the same (trial, seed) gives the same episode
with every one of them off (patchdata.speed.REFERENCE) and on (SHIPPED)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from patchdata import speed
from patchdata.anomaly import AnomalyDetector
from patchdata.dataset.mcap_episode import EpisodeWriter, read_episode
from patchdata.episode import run_episode
from patchdata.rollout import Rollout

TRIAL, SEED = 4, 1_000_000


@pytest.fixture(scope="module")
def small_task():
    from patchdata.tasks import make

    task = make("shape-insertion", camera_height=16, camera_width=16)
    yield task
    task.close()


def _episode(task, path, settings):
    with speed.using(settings), EpisodeWriter(path, fps=20, metadata={"trial": TRIAL}) as writer:
        rollout = Rollout(task, AnomalyDetector(), writer=writer)  # every camera logged with every frame
        result = run_episode(rollout, TRIAL, SEED, task.spec.make_planner)
        writer.write_summary(result.frames, {"outcome": result.outcome.outcome, "unexpected": result.n_unexpected})
    return read_episode(path)


def _without_wall_clock(value):
    """``value`` without its ``planning_time_s`` entries (wall-clock time) at any depth."""
    if isinstance(value, dict):
        return {k: _without_wall_clock(v) for k, v in value.items() if k != "planning_time_s"}
    if isinstance(value, list):
        return [_without_wall_clock(v) for v in value]
    return value


@pytest.mark.slow
def test_the_planner_episode_is_the_same_with_and_without_the_speed_ups(small_task, tmp_path):
    reference = _episode(small_task, tmp_path / "reference.mcap", speed.REFERENCE)
    shipped = _episode(small_task, tmp_path / "shipped.mcap", speed.SHIPPED)
    assert reference.n_frames == shipped.n_frames > 100
    for camera in reference.images:
        assert reference.images[camera] == shipped.images[camera], f"{camera} images differ"
    for column in ("state", "intended", "executed", "waypoint_index", "contact", "anomaly", "sim_states", "joint_pos", "force"):
        np.testing.assert_array_equal(getattr(reference, column), getattr(shipped, column), err_msg=column)
    assert json.dumps(_without_wall_clock(reference.plans)) == json.dumps(_without_wall_clock(shipped.plans))
    assert json.dumps(reference.transitions) == json.dumps(shipped.transitions)
    assert reference.phase == shipped.phase and reference.summary == shipped.summary
