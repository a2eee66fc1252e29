"""The one rollout loop: paired trials, the guard, hand-over, finishers, planning to a goal."""

from __future__ import annotations

import numpy as np
import pytest

from patchdata.anomaly import AnomalyDetector
from patchdata.control import Command, Controller, Decision
from patchdata.geometry import Pose
from patchdata.episode import Redirect, planner_seed, run_episode
from patchdata.rollout import Rollout
from patchdata.tasks import board
from patchdata.tasks.base import down_quat


def _plan_doc(plan) -> dict:
    doc = plan.to_dict()
    doc.pop("planning_time_s")
    return doc


class _Recorded:
    """A minimal episode sink that keeps what it is given."""

    def __init__(self) -> None:
        self.frames, self.phases, self.plans, self.transitions, self.decisions = [], [], [], [], []

    def write_frame(self, frame) -> None:
        self.frames.append(frame)

    def write_phase(self, frame_index, phase, note=""):
        self.phases.append((frame_index, phase))

    def write_plan(self, frame_index, plan):
        self.plans.append(plan)

    def write_transition(self, frame_index, waypoint_index, phase, transition):
        self.transitions.append((frame_index, transition))

    def write_decision(self, frame_index, kind, details):
        self.decisions.append((frame_index, kind, details))

    def write_summary(self, frame_index, summary):
        pass


def test_recorder_and_baseline_make_the_same_plan_for_the_same_trial_and_seed(insertion_task):
    from recorders.config import RecorderConfig
    from recorders.episode import record_episode

    sink = _Recorded()
    recorded = record_episode(Rollout(insertion_task, writer=sink), trial=3, seed=5, config=RecorderConfig(max_expert_steps=10))
    recorded_obs = sink.frames[0].poses
    baseline = run_episode(Rollout(insertion_task), 3, 5, insertion_task.spec.make_planner)
    assert recorded.plan is not None and baseline.plan is not None
    assert _plan_doc(recorded.plan) == _plan_doc(baseline.plan)
    # the recorder observed and rendered every step; perception at the start is the same
    obs = insertion_task.reset(3, 5)
    for key, pose in obs.objects.items():
        np.testing.assert_array_equal(recorded_obs[f"perceived/{key}"][0], pose.position)


class _Hold(Controller):
    """Holds still for ``n`` steps, logging one decision."""

    phase = "policy"

    def __init__(self, n: int) -> None:
        self.n = n
        self.seen = 0
        self._decided = False

    def act(self, obs, images):
        if self.seen >= self.n:
            return None
        self.seen += 1
        return Command(np.concatenate([np.zeros(3), obs.eef_quat, [-1.0]]), self.phase)

    def decisions(self):
        if self._decided:
            return []
        self._decided = True
        return [Decision("handover", {"to": "hold"})]


def test_guard_redirects_and_handover_stops_the_plan_mid_way(insertion_task):
    sink = _Recorded()
    reasons = []
    guarded = {}

    def guard(plan, obs, rollout):
        guarded["waypoints"] = len(plan.waypoints)
        return type(plan)(plan.task, plan.q_start, plan.start, plan.waypoints[:6], plan.planning_time_s, plan.grasp, plan.stats)

    def finisher(reason):
        reasons.append(reason)
        return _Hold(5)

    result = run_episode(
        Rollout(insertion_task, writer=sink, cameras=()),
        4,
        0,
        insertion_task.spec.make_planner,
        guard=guard,
        handover=lambda t: t.index == 2,
        finisher=finisher,
    )
    assert guarded["waypoints"] > 6
    assert [t.index for t in result.transitions] == [0, 1, 2]
    assert result.handover is not None and result.handover.index == 2
    assert reasons == ["handover"] and result.finisher == "handover" and result.finisher_steps == 5
    assert [p for _, p in sink.phases] == ["plan", "policy"]
    assert sink.decisions and sink.decisions[0][1] == "handover"
    assert len(sink.frames) == result.frames == sink.frames[-1].index + 1
    assert [f.phase for f in sink.frames[-5:]] == ["policy"] * 5
    assert all(f.images == {} for f in sink.frames)  # no camera asked for, none rendered
    # each frame is the state before its action: simulator state, poses and joints agree
    for f in sink.frames:
        np.testing.assert_allclose(f.sim_state[1:8], f.joint_pos, atol=1e-12)
        np.testing.assert_allclose(f.poses["eef"][0], f.eef_pos, atol=1e-12)


def test_without_a_planner_the_finisher_acts_from_the_start(insertion_task):
    reasons = []
    result = run_episode(Rollout(insertion_task), 0, 0, None, finisher=lambda r: reasons.append(r) or _Hold(3))
    assert reasons == ["no_planner"] and result.frames == 3 and result.plan is None


def test_a_plan_to_a_goal_pose_ends_within_the_transition_models_bound(insertion_task):
    obs = insertion_task.reset(trial=3, seed=5)
    slot = obs.objects[f"slot/{insertion_task.trial.shape}"]
    grip_above_bottom = board.PIECE_THICKNESS + board.KNOB_HEIGHT - 0.010
    rng = np.random.default_rng(1)
    goal = Pose.of(slot.position + np.array([rng.uniform(-0.01, 0.01), 0.07, grip_above_bottom + 0.005]), down_quat(0.2))

    def to_goal(plan, obs, rollout):
        return Redirect(rollout.planner.plan(obs, goal=goal), "test")

    detector = AnomalyDetector()
    result = run_episode(Rollout(insertion_task, detector), 3, 5, insertion_task.spec.make_planner, guard=to_goal)
    plan = result.executed_plan
    assert plan.phases()[-2:] == ["transport", "place"] and result.finisher is None
    end = insertion_task.observe()
    last = result.transitions[-1]
    bound = detector.model.bound_z * detector.model.sigmas(last.start, last.expected)[0]
    assert np.linalg.norm(end.eef_pos - goal.position) <= bound
    assert np.linalg.norm(plan.waypoints[-1].target.position - goal.position) < 1e-9
    # from there, with the piece in hand, a new plan escapes upwards and goes to another goal
    other = Pose.of(slot.position + np.array([0.07, 0.0, grip_above_bottom + 0.005]), down_quat(0.0))
    again = insertion_task.spec.make_planner(seed=planner_seed(5, 3)).plan(end, goal=other)
    assert again.phases()[0] == "escape" and again.phases()[-1] == "place" and again.grasp["held"]


@pytest.mark.parametrize("task_id", ["shape-insertion", "door-opening"])
def test_spec_names_every_part(task_id):
    from patchdata.tasks import load_entry_point, spec

    s = spec(task_id)
    for entry in (s.entry_point, s.planner, s.expert, s.outcome):
        assert entry is not None and callable(load_entry_point(entry))
    assert s.pick_phases
