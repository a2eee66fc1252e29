"""Reviewed takes in the rollout loop: checkpoints, and accept / discard / redo of a take."""

from __future__ import annotations

import numpy as np

from patchdata.control import Command, Controller, Decision
from patchdata.rollout import Rollout
from patchdata.takes import TaskCheckpoint
from patchdata.vocabulary import DecisionKind
from patchdata.tasks.base import down_quat


class _Sink:
    def __init__(self) -> None:
        self.frames, self.decisions, self.phases = [], [], []

    def write_frame(self, frame) -> None:
        self.frames.append(frame)

    def write_decision(self, frame_index, kind, details) -> None:
        self.decisions.append((frame_index, kind, details))

    def write_phase(self, frame_index, phase, note="") -> None:
        self.phases.append((frame_index, phase))

    def __getattr__(self, name):
        return lambda *a, **k: None


class _Takes(Controller):
    """Moves +x for ``n`` steps per take, then gives the next verdict of ``verdicts``."""

    review = True
    noisy = True
    phase = "expert_reset"

    def __init__(self, verdicts: list[str], n: int = 8) -> None:
        self.verdicts, self.n = list(verdicts), n
        self.starts, self._pending = [], []

    def start(self, task, obs) -> None:
        self.starts.append(np.array(obs.eef_pos))
        self.steps = 0

    def act(self, obs, images):
        if self.steps == self.n:
            self._pending.append(Decision(DecisionKind.REVIEW, {"verdict": self.verdicts.pop(0)}))
            return None
        self.steps += 1
        return Command(np.concatenate([[0.004, 0.0, 0.0], down_quat(0.0), [1.0]]), self.phase)

    def decisions(self):
        out, self._pending = self._pending, []
        return out


def test_a_checkpoint_restores_the_task_exactly(insertion_task):
    task = insertion_task
    task.reset(trial=5, seed=1)
    for i in range(12):
        task.step(np.concatenate([[0.0, 0.003, -0.002], down_quat(0.1), [1.0 if i > 4 else -1.0]]))
    checkpoint = TaskCheckpoint.capture(task)
    actions = [np.concatenate([[0.004 * np.sin(i), 0.003, 0.001], down_quat(0.05 * i), [-1.0 if i % 7 < 3 else 1.0]]) for i in range(30)]

    def run():
        out = [task.step(a) for a in actions]
        return np.array([o.eef_pos for o in out]), np.array(task.sim.data.qpos), task.gripper_width(), task.steps, task.commanded_position()

    first = run()
    checkpoint.restore(task)
    again = run()
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a, b)


def test_redo_drops_the_take_and_starts_again_from_its_first_state(insertion_task):
    sink = _Sink()
    rollout = Rollout(insertion_task, writer=sink, cameras=(), noise=0.005)
    start = rollout.reset(trial=1, seed=0)
    controller = _Takes(["redo", "accept"])
    result = rollout.run(controller)
    assert result.review == "accepted" and result.redos == 1 and result.steps == 8
    np.testing.assert_array_equal(controller.starts[0], controller.starts[1])
    assert [f.index for f in sink.frames] == list(range(8)), "only the kept take is written, from frame 0"
    np.testing.assert_array_equal(sink.frames[0].eef_pos, start.eef_pos)
    assert [(i, k, d["verdict"]) for i, k, d in sink.decisions] == [(0, DecisionKind.REVIEW, "redo"), (0, DecisionKind.REVIEW, "accept")]
    assert sink.decisions[0][2]["take_frames"] == 8
    assert rollout.frames == 8 and len(rollout.forces) == 8


def test_discard_leaves_nothing_of_the_take_and_the_task_where_it_started(insertion_task):
    sink = _Sink()
    rollout = Rollout(insertion_task, writer=sink, cameras=(), noise=0.005)
    start = rollout.reset(trial=1, seed=0)
    result = rollout.run(_Takes(["discard"]))
    assert result.review == "discarded" and result.steps == 0 and rollout.frames == 0
    assert sink.frames == [] and sink.phases == []
    assert [d["verdict"] for _, _, d in sink.decisions] == ["discard"]
    np.testing.assert_allclose(insertion_task.observe().eef_pos, start.eef_pos, rtol=0, atol=1e-9)  # a nanometre: the restored state


def test_a_take_ended_without_a_verdict_is_accepted_and_others_are_not_buffered(insertion_task):
    class Plain(_Takes):
        review = False

    for cls, review in ((_Takes, "accepted"), (Plain, None)):
        sink = _Sink()
        rollout = Rollout(insertion_task, writer=sink, cameras=())
        rollout.reset(trial=1, seed=0)
        controller = cls(["accept"])
        controller.act = lambda obs, images, c=controller: None if c.steps == 3 else c.__class__.act(c, obs, images)
        result = rollout.run(controller)
        assert result.review == review and len(sink.frames) == 3 == result.steps
