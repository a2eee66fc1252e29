"""Adding a task is one module and one register() call: a throwaway task with its own planner
and expert records an episode through the unchanged recorder."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from patchdata.geometry import Pose
from patchdata.planning.plan import NoPlanError, Plan, PlanBuilder
from patchdata.tasks import register, unregister
from patchdata.tasks.outcome import Outcome
from patchdata.tasks.shape_insertion import ShapeInsertionTask

TASK_ID = "throwaway-lift-v0"


class LiftTask(ShapeInsertionTask):
    """The insertion scene, but the task is to raise the hand 4 cm."""

    def describe_trial(self, trial: int) -> str:
        return f"trial {trial}: raise the hand 4 cm"

    def _on_episode_start(self) -> None:
        self.start_z = float(self.eef_pose().position[2])


def judge_lift(task: LiftTask) -> Outcome:
    """Success once the hand is 4 cm above where it started."""
    rise = float(task.eef_pose().position[2]) - task.start_z
    return Outcome("success" if rise > 0.035 else "failure", "raised" if rise > 0.035 else "not_raised", {"rise_m": round(rise, 4)})


class UpPlanner:
    """Plans 2 cm straight up in two waypoints (the model's configuration is the start's);
    in trial 0 of the ``gap`` variant it finds no plan."""

    no_plan_trials: tuple[int, ...] = ()

    def __init__(self, seed=(0, 0, 0)) -> None:
        self.seed = seed

    def plan(self, obs, goal: Pose | None = None) -> Plan:
        if self.seed[1] in self.no_plan_trials:
            raise NoPlanError("test_no_plan", "this trial has no plan")
        start = Pose.of(obs.eef_pos, obs.eef_quat)
        builder = PlanBuilder(start)
        for k in (1, 2):
            builder.add("up", obs.joint_pos, Pose.of(obs.eef_pos + [0.0, 0.0, 0.01 * k], obs.eef_quat), -1.0)
        return Plan(TASK_ID, np.asarray(obs.joint_pos), start, tuple(builder.waypoints), 0.0)


class GapPlanner(UpPlanner):
    no_plan_trials = (0,)


class UpExpert:
    """Raises the hand another 2 cm, in 4 steps, then holds for 10; declines (does nothing)
    where there was no plan."""

    def __init__(self, task, config=None) -> None:
        self.task = task

    def actions(self) -> Iterator[tuple[np.ndarray, str]]:
        if self.task.trial_index in GapPlanner.no_plan_trials and self.task.spec.planner.endswith("GapPlanner"):
            return
        quat = np.array(self.task.eef_pose().quat)
        for _ in range(4):
            yield np.concatenate([[0.0, 0.0, 0.005], quat, [-1.0]]), "reset"
        for _ in range(10):
            yield np.concatenate([np.zeros(3), quat, [-1.0]]), "skill"


@pytest.fixture
def lift_task_id():
    register(
        id=TASK_ID,
        entry_point=f"{__name__}:LiftTask",
        description="Raise the hand (a throwaway test task)",
        n_trials=2,
        planner=f"{__name__}:UpPlanner",
        expert=f"{__name__}:UpExpert",
        outcome=f"{__name__}:judge_lift",
        pick_phases=("up",),
    )
    yield TASK_ID
    unregister(TASK_ID)


def test_a_registered_task_records_with_its_own_planner_and_expert(lift_task_id, tmp_path):
    from patchdata.dataset.mcap_episode import read_episode
    from patchdata.dataset.session import Session
    from patchdata.dataset.validate import session_info
    from recorders.config import RecorderConfig
    from recorders.record import record_session

    root = tmp_path / "lift"
    record_session(root, RecorderConfig(task=lift_task_id, episodes=1, mode="full-demo", camera_size=32))
    info = session_info(root)
    assert info["valid"], info["problems"]
    assert info["task"] == lift_task_id and info["demos"] == 1 and info["outcomes"] == {"success": 1}
    episode = read_episode(Session(root).episode_paths()[0], with_images=False)
    assert [t["phase"] for t in episode.transitions] == ["up", "up"]
    assert set(episode.phase) == {"plan", "expert_reset", "expert_skill"}
    assert episode.phase.count("expert_reset") == 4 and episode.phase.count("expert_skill") == 10


@pytest.fixture
def gap_task_id():
    task_id = "throwaway-gap-v0"
    register(
        id=task_id,
        entry_point=f"{__name__}:LiftTask",
        description="no plan in trial 0",
        n_trials=2,
        planner=f"{__name__}:GapPlanner",
        expert=f"{__name__}:UpExpert",
        outcome=f"{__name__}:judge_lift",
        pick_phases=("up",),
    )
    yield task_id
    unregister(task_id)


def test_an_episode_without_frames_keeps_the_episode_numbers_joinable(gap_task_id, tmp_path):
    from patchdata.dataset.readers import lerobot_episode_map
    from patchdata.dataset.session import Session
    from patchdata.dataset.validate import session_info
    from recorders.config import RecorderConfig
    from recorders.record import record_session

    root = tmp_path / "gap"
    record_session(root, RecorderConfig(task=gap_task_id, episodes=2, mode="full-demo", camera_size=32))
    info = session_info(root)
    assert info["valid"], info["problems"]
    assert info["episodes"] == 2 and info["lerobot_episodes"] == 1
    assert lerobot_episode_map(Session(root)) == {1: 0}  # LeRobot numbers 0 what patchdata numbers 1
