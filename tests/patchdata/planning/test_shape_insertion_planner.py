"""The shape-insertion planner: plan structure, collision-freedom, grasp choice, no-plan cases."""

from __future__ import annotations

import numpy as np
import pytest

from patchdata.geometry import Pose
from patchdata.planning.plan import NoPlanError
from patchdata.planning.rrt import interpolate
from patchdata.planning.shape_insertion_planner import InsertionPlanner, insertion_scene
from patchdata.planning.world_model import WorldModel, panda_home
from patchdata.tasks import board
from patchdata.tasks.base import Observation

PHASES = ["approach", "descend", "grasp", "lift", "transport", "insert", "press", "release", "retreat"]


def observation(objects: dict[str, Pose], q: np.ndarray | None = None) -> Observation:
    """An observation built by hand: the planner needs nothing else."""
    return Observation(np.zeros(3), np.array([0, 0, 0, 1.0]), 0.08, False, np.zeros(3), panda_home() if q is None else q, objects)


def nominal_objects(shape: str = "rectangle", start: str = "oval", obstacle: bool = False) -> dict[str, Pose]:
    cx, cy = board.cell_center(start)
    gx, gy = board.cell_center(shape)
    objects = {f"piece/{shape}": Pose.of([cx, cy, 0.82]), f"slot/{shape}": Pose.of([gx, gy, 0.82])}
    if obstacle:
        trial = next(t for t in board.trials() if t.shape == shape and t.start_cell == start)
        place = board.obstacle_placement(trial)
        from patchdata.geometry import yaw_quat

        objects["obstacle/box"] = Pose.of([*place.center_xy, 0.82 + board.OBSTACLE_SIZE[2] / 2], yaw_quat(place.yaw))
    return objects


def replay_collisions(plan, objects, shape) -> list[str]:
    """Phases of the plan whose joint path collides in a freshly built model."""
    scene, _ = insertion_scene(objects, shape)
    world = WorldModel(scene)
    bad = []
    q_prev = plan.q_start
    for wp in plan.waypoints:
        if wp.phase == "grasp":
            world.attach("piece", wp.target, fingers=board.KNOB_RADIUS + 0.0005)
        if wp.phase == "release":
            world.detach(wp.q)
        if wp.phase != "press":
            if any(world.in_collision(q) for q in interpolate(q_prev, wp.q, 0.005)):
                bad.append(wp.phase)
        q_prev = wp.q
    return bad


@pytest.fixture(scope="module")
def plan_no_obstacle():
    objects = nominal_objects("square", "heart")
    return objects, InsertionPlanner().plan(observation(objects))


def test_plan_structure_actions_and_predicted_contact(plan_no_obstacle):
    _, plan = plan_no_obstacle
    assert plan.phases() == PHASES
    assert [wp.index for wp in plan.waypoints] == list(range(len(plan.waypoints)))
    previous = plan.start.position
    for wp in plan.waypoints:
        assert wp.action.shape == (8,)
        assert np.allclose(wp.action[:3], wp.target.position - previous, atol=1e-9)
        assert np.allclose(wp.action[3:7], wp.target.quat)
        assert wp.action[7] == wp.gripper
        previous = wp.target.position
    assert [wp.phase for wp in plan.waypoints if wp.contact] == ["press"]
    press = next(wp for wp in plan.waypoints if wp.phase == "press")
    assert press.expected.pos[2] > press.target.pos[2]  # expected to stop on the slot floor
    grip = {wp.phase: wp.gripper for wp in plan.waypoints}
    assert grip["approach"] == -1 and grip["transport"] == 1 and grip["retreat"] == -1


def test_insertion_is_a_straight_top_down_descent_to_the_perceived_slot(plan_no_obstacle):
    objects, plan = plan_no_obstacle
    slot = objects["slot/square"].position
    descent = [wp for wp in plan.waypoints if wp.phase in ("insert", "press")]
    xy = np.array([wp.target.position[:2] for wp in descent])
    assert np.allclose(xy, slot[:2], atol=1e-6)
    z = [wp.target.pos[2] for wp in descent]
    assert all(b < a for a, b in zip(z[:-1], z[1:]))
    steps = np.diff(z)[-4:-1]
    assert np.all(np.abs(steps) <= 0.0051)  # fine steps near the board


def test_plan_is_collision_free_in_the_model(plan_no_obstacle):
    objects, plan = plan_no_obstacle
    assert replay_collisions(plan, objects, "square") == []


def test_the_chosen_grasp_minimises_the_joint_distance(plan_no_obstacle):
    objects, plan = plan_no_obstacle
    planner = InsertionPlanner()
    scene, frames = insertion_scene(objects, "square")
    world = WorldModel(scene)
    candidates, _ = planner._candidates(world, plan.q_start, "square", frames, np.random.default_rng(0))
    costs = [c.cost for c in candidates]
    assert costs == sorted(costs)
    assert plan.stats["grasp_rank"] == 0
    assert plan.grasp["cost_rad"] == pytest.approx(costs[0], abs=1e-3)
    assert plan.grasp["cost_rad"] == pytest.approx(float(np.linalg.norm(plan.q_start - candidates[0].qs["seat"])), abs=1e-3)


def test_plans_around_the_obstacle_without_entering_it():
    objects = nominal_objects("rectangle", "circle", obstacle=True)
    plan = InsertionPlanner().plan(observation(objects))
    assert replay_collisions(plan, objects, "rectangle") == []
    scene, _ = insertion_scene(objects, "rectangle", obstacle_clearance_m=0.0)
    assert any(s.name == "obstacle" for s in scene.static)


def test_a_goal_plan_beside_the_obstacle_keeps_the_seated_hand_clear_of_it():
    """Trial 18 (square beside the obstacle): seated at the goal's yaw, the fingers close towards
    the box and the outer finger touches it; the plan turns the grasp a quarter (the square's
    symmetry) so that the hand, seated in the slot, stays outside the obstacle's halo."""
    from patchdata.tasks.base import down_quat

    objects = nominal_objects("square", "heart", obstacle=True)
    slot = objects["slot/square"].position
    goal = Pose.of(slot + [0.003, -0.037, 0.035], down_quat(0.0))
    plan = InsertionPlanner().plan(observation(objects), goal=goal)
    assert plan.grasp["finish_clash"] == 0 and plan.grasp["quarter_turns"] != 0
    assert plan.grasp["pick_in_halo"] is False
    scene, frames = insertion_scene(objects, "square")
    candidates, _ = InsertionPlanner()._candidates(WorldModel(scene), plan.q_start, "square", frames, np.random.default_rng(0), goal)
    ranks = [(c.pick_in_halo, c.finish_clash) for c in candidates]
    assert ranks == sorted(ranks) and any(c.finish_clash for c in candidates if c.quarter_turns == 0)
    scene, frames = insertion_scene(nominal_objects("square", "heart"), "square")
    clear, _ = InsertionPlanner()._candidates(WorldModel(scene), plan.q_start, "square", frames, np.random.default_rng(0), goal)
    assert all(c.finish_clash == 0 and not c.pick_in_halo and c.quarter_turns == 0 for c in clear)  # nothing to keep clear of


def test_infeasible_grasp_is_reported():
    objects = nominal_objects("circle", "heart")
    piece = objects["piece/circle"]
    objects["obstacle/box"] = Pose.of(piece.position + [0.0, 0.0, 0.05])  # a box standing on the piece
    with pytest.raises(NoPlanError) as info:
        InsertionPlanner().plan(observation(objects))
    assert info.value.reason == "no_feasible_grasp"
    assert "circle" in str(info.value)


def test_unreachable_goal_is_reported():
    objects = nominal_objects("circle", "heart")
    objects["slot/circle"] = Pose.of([1.6, 0.0, 0.82])  # far out of reach
    with pytest.raises(NoPlanError) as info:
        InsertionPlanner().plan(observation(objects))
    assert info.value.reason == "no_feasible_grasp"
    assert "above_unreachable" in info.value.details["rejected"]


def test_missing_perception_is_reported():
    with pytest.raises(NoPlanError) as info:
        InsertionPlanner().plan(observation({"piece/circle": Pose.of([0, 0, 0.82])}), shape="circle")
    assert info.value.reason == "not_perceived"
