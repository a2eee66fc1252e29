"""HG-DAgger at the controller level: a person takes over from a learned controller and hands back.

A stand-in skill (a constant step to the right, counting the observations it is shown) runs
inside :class:`TakeoverExpert` on the rollout loop, headless, with a keyboard device fed by a
script: Shift+T at device read K, two key taps, Shift+G at read M. The frames say who drove
(phase and driver series), and between K and M the executed actions are the person's.
"""

from __future__ import annotations

import numpy as np
import pytest

from patchdata.control import Command, Controller
from patchdata.experts.takeover import PERSON, SKILL, TakeoverExpert
from patchdata.experts.teleop import TeleopConfig
from patchdata.experts.teleop_keys import BINDINGS, KeyboardDevice, viewer_conflicts
from patchdata.rollout import Rollout
from patchdata.viewer import entities as E
from patchdata.vocabulary import DecisionKind, Phase

BETA = 0.005
K, M = 5, 45
"""Shift+T at device read K, Shift+G at read M (one read a control step)."""
SKILL_STEP = np.array([0.002, 0.0, 0.0])


class _Sink:
    """Keeps frames and decisions (a rollout writer without rendering)."""

    def __init__(self) -> None:
        self.frames, self.decisions = [], []

    def write_frame(self, frame) -> None:
        self.frames.append(frame)

    def write_decision(self, frame_index, kind, details) -> None:
        self.decisions.append((frame_index, kind, details))

    def __getattr__(self, name):
        return lambda *a, **k: None


class StepRight(Controller):
    """A stand-in learned skill: 2 mm to the right every step, gripper closed; counts what it sees."""

    phase = Phase.SKILL

    def __init__(self, steps: int = 60) -> None:
        self.steps, self.acted, self.observed = steps, 0, 0

    def start(self, task, obs) -> None:
        self.acted = self.observed = 0

    def act(self, obs, images):
        if self.acted >= self.steps:
            return None
        self.acted += 1
        return Command(np.concatenate([SKILL_STEP, obs.eef_quat, [1.0]]), self.phase)

    def observe(self, obs) -> None:
        self.observed += 1


class Script:
    """Taps keys at given device reads."""

    def __init__(self, taps) -> None:
        self.taps, self.reads = taps, 0

    def __call__(self, keys: KeyboardDevice) -> None:
        for key, shift in self.taps.get(self.reads, []):
            keys.tap(key, shift)
        self.reads += 1


def _run(task, taps, max_steps=80, skill_steps=60):
    rollout = Rollout(task, writer=(sink := _Sink()), cameras=(), noise=BETA)
    rollout.reset(trial=0, seed=3)
    keys = KeyboardDevice()
    keys.feeders[:] = [Script(taps)]
    skill = StepRight(skill_steps)
    expert = TakeoverExpert(task, skill, keys, TeleopConfig(), viewer=False, out=None)
    result = rollout.run(expert, max_steps=max_steps)
    return sink, expert, skill, result


def test_the_takeover_keys_are_no_viewer_shortcut():
    keys = {(b.key, b.shift): b.command for b in BINDINGS}
    assert keys[("t", True)] == "takeover" and keys[("g", True)] == "hand_back"
    assert viewer_conflicts() == []


def test_takeover_at_k_and_hand_back_at_m_the_person_drives_in_between(insertion_task):
    taps = {K: [("t", True)], K + 14: [("up", True)], K + 30: [("right", False)], M: [("g", True)]}
    sink, expert, skill, result = _run(insertion_task, taps)
    frames = sink.frames
    phases = [f.phase for f in frames]
    assert phases[:K] == [Phase.SKILL] * K
    assert phases[K:M] == [Phase.EXPERT_TAKEOVER] * (M - K)
    assert set(phases[M:]) == {Phase.SKILL} and len(phases) == 80  # the skill drives on to the step limit
    assert [E.driver_code(p) for p in phases[K - 1 : K + 1]] == [1, 3] and E.driver_code(phases[M]) == 1
    intended = np.array([f.intended for f in frames])
    executed = np.array([f.executed for f in frames])
    skill_rows = [i for i, p in enumerate(phases) if p == Phase.SKILL]
    np.testing.assert_array_equal(executed[skill_rows], intended[skill_rows])  # the skill: no noise
    np.testing.assert_allclose(intended[skill_rows, :3], np.tile(SKILL_STEP, (len(skill_rows), 1)), atol=1e-7)
    person = intended[K:M]
    # the person's actions: the setpoint moved to the hand first, then two taps, else the hand held
    anchor = frames[K].eef_pos - frames[K].commanded_pos
    np.testing.assert_allclose(person[0, :3], anchor, atol=1e-6)
    lengths = np.linalg.norm(person[1:, :3], axis=1)
    taps_at = np.flatnonzero(lengths > 1e-9) + 1
    assert len(taps_at) == 2 and np.allclose(lengths[taps_at - 1], 0.01), lengths
    assert person[taps_at[0], 2] == pytest.approx(0.01)  # Shift+Up raises the hand
    assert np.all(person[:, 7] == 1.0), "the gripper stays as the skill left it (closed)"
    # executed: the person's, with DART noise on the two key steps only (half the step at most)
    idle = [i for i in range(1, M - K) if i not in taps_at]
    np.testing.assert_array_equal(executed[K:M][idle], person[idle])
    noise = executed[K:M][taps_at, :3] - person[taps_at, :3]
    assert np.all(np.abs(noise) <= 0.5 * 0.01 + 1e-7) and np.abs(noise).max() > 1e-4
    assert not np.allclose(executed[K:M, :3], SKILL_STEP, atol=1e-4), "the skill's step is not executed while the person drives"
    # who drove, counted and logged; the skill saw every observation while the person drove
    assert (expert.takeovers, expert.person_frames, expert.skill_frames) == (1, M - K, 80 - (M - K))
    assert skill.observed == M - K and skill.acted == 80 - (M - K)
    kinds = [(frame, kind) for frame, kind, _ in sink.decisions]
    assert kinds == [(K, DecisionKind.TAKEOVER), (M, DecisionKind.HAND_BACK)]
    assert sink.decisions[1][2]["why"] == "Shift+G"
    assert expert.driver == SKILL and result.steps == 80


def test_enter_ends_the_episode_and_the_takeovers_time_hands_back(insertion_task):
    sink, expert, _, result = _run(insertion_task, {2: [("t", True)], 10: [("enter", False)]})
    assert result.finished and len(sink.frames) == 10 and expert.ended == "ended by the operator (Enter)"
    assert expert.driver == PERSON and expert.person_frames == 8

    short = TeleopConfig(budget_s=1.0)  # 20 steps a take-over
    rollout = Rollout(insertion_task, writer=(sink := _Sink()), cameras=(), noise=BETA)
    rollout.reset(trial=0, seed=3)
    keys = KeyboardDevice()
    keys.feeders[:] = [Script({2: [("t", True)]})]
    expert = TakeoverExpert(insertion_task, StepRight(30), keys, short, viewer=False, out=None)
    rollout.run(expert, max_steps=60)
    phases = [f.phase for f in sink.frames]
    assert phases.count(Phase.EXPERT_TAKEOVER) == 21  # the anchor step, then 20 steps of time
    assert sink.decisions[-1][1] == DecisionKind.HAND_BACK and sink.decisions[-1][2]["why"] == "the take-over's time was up"
    assert expert.ended == "the skill ended" and phases[-1] == Phase.SKILL


def test_the_panel_says_who_drives_and_the_keys(insertion_task):
    rollout = Rollout(insertion_task)
    obs = rollout.reset(trial=0, seed=3)
    keys = KeyboardDevice()
    expert = TakeoverExpert(insertion_task, StepRight(), keys, TeleopConfig(), viewer=False, out=None)
    expert.start(insertion_task, obs)
    status = dict(expert.status())
    assert "learned skill" in status["Driving"] and "Shift+T" in status["Next"]
    table = dict(expert.keys())
    assert "take over" in table["Shift+T"] and "back" in table["Shift+G"] and "end the episode" in table["Enter"]
    assert "watch the learned skill" in expert.instructions()
    expert._switch(PERSON, obs, "Shift+T")
    assert "you" in dict(expert.status())["Driving"] and "Time left" in dict(expert.status())
