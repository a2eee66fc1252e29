"""The scripted expert finishes shape insertion from model-failure states, under DART noise."""

from __future__ import annotations

import numpy as np
import pytest

from patchdata.experts import DartNoise, ScriptedInsertionExpert
from patchdata.probes import open_loop_insertion


def _failure_then_expert(task, trial: int, beta: float = 0.005) -> tuple[str, set[str]]:
    task.reset(trial=trial, seed=0)
    # the open-loop insertion at the perceived slot, stopped at the first contact: a model failure
    open_loop_insertion(task, poses="perceived", stop=lambda obs: obs.contact)
    expert = ScriptedInsertionExpert(task)
    noise = DartNoise(beta, np.random.default_rng(trial))
    segments = []
    for intended, segment in expert.actions():
        task.step(noise.apply(intended))
        if not segments or segments[-1] != segment:
            segments.append(segment)
    return task.outcome().outcome, segments


def test_segments_are_reset_then_skill(insertion_task):
    outcome, segments = _failure_then_expert(insertion_task, trial=4)
    assert segments == ["reset", "skill"]
    assert outcome == "success"


@pytest.mark.slow
def test_success_rate_from_failure_states(insertion_task):
    outcomes = [_failure_then_expert(insertion_task, trial)[0] for trial in range(insertion_task.n_trials)]
    rate = outcomes.count("success") / len(outcomes)
    print(f"scripted expert from failure states, DART beta 5 mm: {outcomes.count('success')}/{len(outcomes)} success")
    assert rate >= 0.85, outcomes
