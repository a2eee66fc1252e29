"""The failure is real: open-loop insertion fails at the perceived slot, works at the true one."""

from __future__ import annotations

import pytest

from patchdata.probes import open_loop_insertion


def test_rejects_unknown_pose_source(insertion_task):
    insertion_task.reset(trial=0, seed=0)
    with pytest.raises(ValueError, match="poses must be"):
        open_loop_insertion(insertion_task, poses="guessed")


@pytest.mark.slow
def test_perception_error_makes_open_loop_insertion_fail(insertion_task):
    task = insertion_task
    perceived, true = [], []
    for trial in range(task.n_trials):
        task.reset(trial=trial, seed=0)
        perceived.append(open_loop_insertion(task, poses="perceived").outcome.outcome)
        task.reset(trial=trial, seed=0)
        result = open_loop_insertion(task, poses="true")
        assert result.grasped
        true.append(result.outcome.outcome)
    n = task.n_trials
    not_success = sum(o != "success" for o in perceived)
    assert not_success >= 0.7 * n, f"perceived-slot insertion succeeded too often: {perceived}"
    assert true.count("success") >= 0.9 * n, f"true-slot insertion failed too often: {true}"
