"""Executing plans on the true simulation: free space is nominal, the board is not."""

from __future__ import annotations

import numpy as np

from patchdata.anomaly import AnomalyDetector, TransitionModel
from patchdata.geometry import Pose
from patchdata.planning.plan import Plan, PlanBuilder
from patchdata.planning.rrt import birrt
from patchdata.planning.segments import cartesian_line, path_waypoints
from patchdata.planning.shape_insertion_planner import InsertionPlanner, insertion_scene
from patchdata.planning.world_model import WorldModel
from patchdata.episode import execute_plan
from patchdata.tasks.base import down_quat


def free_space_plan(obs) -> Plan:
    """Joint-space and straight moves well above the board, gripper open, no contact."""
    scene, _ = insertion_scene(obs.objects, next(k.split("/")[1] for k in obs.objects if k.startswith("slot/")))
    world = WorldModel(scene)
    rng = np.random.default_rng(0)
    q0 = np.asarray(obs.joint_pos)
    start = world.grip_pose(q0)
    builder = PlanBuilder(start)
    a = Pose.of([0.05, -0.15, 0.93], down_quat(0.4))
    from patchdata.planning.ik import solve_ik

    qa = solve_ik(world, a, q0, rng, q_ref=q0)
    path = birrt(q0, qa, world.in_collision, world.limits, rng=rng)
    for p in path_waypoints(world, path):
        builder.add("move", p.q, p.pose, -1.0)
    b = Pose.of([-0.05, 0.12, 0.90], down_quat(-0.3))
    for p in cartesian_line(world, qa, a, b, 0.03, rng, q_ref=q0):
        builder.add("line", p.q, p.pose, -1.0)
    return Plan("free-space", q0, start, tuple(builder.waypoints), 0.0)


def test_free_space_motion_yields_no_unexpected_transition(insertion_task):
    obs = insertion_task.reset(trial=4, seed=0)
    plan = free_space_plan(obs)
    assert len(plan.waypoints) >= 8
    for model in (TransitionModel(), TransitionModel.authors()):
        insertion_task.reset(trial=4, seed=0)
        result = execute_plan(insertion_task, plan, AnomalyDetector(model))
        assert result.completed
        assert len(result.transitions) == len(plan.waypoints)
        assert result.n_unexpected == 0, [t.to_dict() for t in result.transitions if t.unexpected]
        assert all(t.error_pos_m < 0.005 for t in result.transitions)


def test_insertion_at_the_perceived_slot_is_flagged_near_the_board(insertion_task):
    obs = insertion_task.reset(trial=0, seed=0)
    plan = InsertionPlanner().plan(obs)
    result = execute_plan(insertion_task, plan, AnomalyDetector())
    assert result.outcome.outcome in ("partial", "failure")
    first = result.first_unexpected
    assert first is not None and first.phase in ("insert", "press")
    assert all(t.phase in ("insert", "press", "release") for t in result.transitions if t.unexpected)
    record = first.to_dict()
    assert record["expected"]["contact"] is False and record["observed"]["contact"] is True


def test_stop_on_unexpected_ends_the_plan_there(insertion_task):
    from patchdata.planning.executor import ExecutorConfig

    obs = insertion_task.reset(trial=0, seed=0)
    plan = InsertionPlanner().plan(obs)
    result = execute_plan(insertion_task, plan, AnomalyDetector(), ExecutorConfig(stop_on_unexpected=True))
    assert not result.completed
    assert result.stopped_at == result.transitions[-1].index
    assert result.n_unexpected == 1
