"""The scripted door expert opens the real door, with DART noise, from the start state and from
wherever a plan stopped (real physics, the true curved handle, no mocks)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from patchdata.experts.dart import DartNoise
from patchdata.experts.door_scripted import ScriptedDoorExpert


@pytest.fixture(scope="module")
def door_task():
    from patchdata.tasks import make

    task = make("door-opening", camera_height=48, camera_width=48)
    yield task
    task.close()


def run_expert(task, seed: int, beta: float = 0.005) -> dict[str, int]:
    """Step the task with the expert's actions plus DART noise; count actions per segment."""
    noise = DartNoise(beta, np.random.default_rng(seed))
    counts: dict[str, int] = {}
    order: list[str] = []
    for intended, segment in ScriptedDoorExpert(task).actions():
        assert intended.shape == (8,)
        task.step(noise.apply(intended))
        counts[segment] = counts.get(segment, 0) + 1
        if not order or order[-1] != segment:
            order.append(segment)
    assert order in (["reset", "skill"], ["skill"]), order
    return counts


def run_plan_until(task, trial: int, phase: str, fraction: float = 1.0) -> None:
    """Reset ``trial`` and execute the planner's plan up to ``fraction`` of its ``phase``."""
    from patchdata.anomaly import AnomalyDetector
    from patchdata.planning import make_planner
    from patchdata.episode import execute_plan

    obs = task.reset(trial=trial, seed=0)
    plan = make_planner("door-opening", 0).plan(obs)
    indices = [i for i, wp in enumerate(plan.waypoints) if wp.phase == phase]
    stop = indices[max(0, int(math.ceil(fraction * len(indices))) - 1)]
    execute_plan(task, dataclasses.replace(plan, waypoints=plan.waypoints[: stop + 1]), AnomalyDetector())


def test_start_state_needs_a_grasp_of_the_real_lever(door_task):
    door_task.reset(trial=0, seed=0)
    expert = ScriptedDoorExpert(door_task)
    assert not expert.holding()
    grasp = expert.grasp_pose()
    true = door_task.true_grasp_pose()
    assert np.allclose(grasp.position, true.position)
    door_task.sim.data.qpos[door_task.env.hinge_qpos_addr] = math.radians(20.0)
    door_task.sim.forward()
    moved = ScriptedDoorExpert(door_task).grasp_pose()
    assert np.linalg.norm(moved.position - grasp.position) > 0.1, "the grasp follows the door's angle"
    door_task.reset(trial=0, seed=0)


@pytest.mark.slow
def test_expert_opens_the_door_from_the_start_state(door_task):
    door_task.reset(trial=0, seed=0)
    counts = run_expert(door_task, seed=0)
    assert counts["reset"] > 0 and counts["skill"] > 0
    outcome = door_task.outcome()
    assert outcome.outcome == "success", outcome
    assert door_task.gripper_width() > 0.05, "the expert lets go of the handle at the end"


@pytest.mark.slow
def test_expert_pulls_on_from_the_middle_of_the_planned_turn(door_task):
    run_plan_until(door_task, trial=2, phase="turn", fraction=0.5)
    angle = door_task.hinge_angle()
    assert math.radians(5.0) < angle < math.radians(35.0)
    expert = ScriptedDoorExpert(door_task)
    assert expert.holding(), "mid-turn the planner's hand holds the lever"
    counts = run_expert(door_task, seed=1)
    assert "reset" not in counts, "holding the handle, the expert pulls with the grasp it finds"
    assert door_task.outcome().outcome == "success"
    assert door_task.hinge_angle() > angle + math.radians(10.0)


@pytest.mark.slow
def test_expert_regrasps_after_the_hand_let_go_mid_turn(door_task):
    """The hand opened at the lever with the door half open: back off, grasp the real lever
    where it is now, pull on."""
    run_plan_until(door_task, trial=7, phase="turn", fraction=0.5)
    for _ in range(15):
        door_task.step(door_task.hold_action(-1.0))
    angle = door_task.hinge_angle()
    assert angle > math.radians(10.0) and door_task.gripper_width() > 0.06
    expert = ScriptedDoorExpert(door_task)
    assert not expert.holding()
    counts = run_expert(door_task, seed=2)
    assert counts["reset"] > 0
    assert door_task.outcome().outcome == "success"
    assert door_task.hinge_angle() > angle + math.radians(10.0)
