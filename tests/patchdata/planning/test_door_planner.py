"""The door planner: an SE(3) arc about the model's hinge once the bar is grasped."""

from __future__ import annotations

import numpy as np
import pytest

from patchdata.geometry import Pose
from patchdata.planning.door_planner import DoorPlanner
from patchdata.planning.segments import screw_interpolate
from patchdata.tasks.door_opening import planner_handle_model, rotate_about_axis


@pytest.fixture(scope="module")
def door_task():
    from patchdata.tasks import make

    task = make("door-opening")
    yield task
    task.close()


def test_door_plan_turns_about_the_model_hinge(door_task):
    obs = door_task.reset(trial=0, seed=0)
    plan = DoorPlanner().plan(obs)
    assert plan.phases() == ["approach", "reach", "grasp", "turn", "release", "retreat"]
    assert not any(wp.contact for wp in plan.waypoints)
    model = planner_handle_model()
    handle = obs.objects["handle/door"]
    point, axis = model.hinge(handle)
    turn = [wp for wp in plan.waypoints if wp.phase == "turn"]
    grasp = next(wp for wp in plan.waypoints if wp.phase == "grasp")
    radius = lambda p: np.linalg.norm(np.cross(p - point, axis))  # noqa: E731
    for wp in turn:
        assert radius(wp.target.position) == pytest.approx(radius(grasp.target.position), abs=1e-6)
        assert np.dot(wp.target.position - grasp.target.position, axis) == pytest.approx(0.0, abs=1e-6)
    end = model.opened(grasp.target, handle, model.open_angle)
    assert np.allclose(turn[-1].target.position, end.position, atol=1e-6)


def test_screw_interpolation_is_the_hinge_arc():
    start = Pose.of([0.3, 0.1, 1.0], [0.0, 0.7071068, 0.0, 0.7071068])
    point, axis = np.array([0.1, 0.5, 0.2]), np.array([0.0, 0.0, 1.0])
    end = rotate_about_axis(start, point, axis, 0.7)
    for t in (0.0, 0.3, 1.0):
        a = screw_interpolate(start, end, t)
        b = rotate_about_axis(start, point, axis, 0.7 * t)
        assert np.allclose(a.position, b.position, atol=1e-9)
        assert abs(abs(np.dot(a.quat, b.quat)) - 1.0) < 1e-9


@pytest.mark.slow
def test_compliant_pull_meets_the_predicted_no_contact(door_task):
    """The model predicts no contact while the held door turns (nothing penetrates); with the
    arm compliant while holding, the wrist indeed stays below the contact threshold during the
    turn, and the plan opens the door."""
    from patchdata.anomaly import AnomalyDetector
    from patchdata.control import Command, Controller
    from patchdata.planning.executor import PlanExecutor
    from patchdata.rollout import Rollout

    obs = door_task.reset(trial=0, seed=0)
    plan = DoorPlanner().plan(obs)
    turn = {wp.index for wp in plan.waypoints if wp.phase == "turn"}
    assert not any(plan.waypoints[i].contact for i in turn)
    forces: list[float] = []

    class WatchTurn(Controller):
        """The plan's executor, noting the wrist force and the arm's mode while it turns."""

        def __init__(self):
            self.inner = PlanExecutor(plan)

        def start(self, task, o):
            self.inner.start(task, o)

        def act(self, o, images):
            out = self.inner.act(o, images)
            if isinstance(out, Command) and out.waypoint in turn:
                forces.append(float(np.linalg.norm(o.force)))
                assert door_task.arm_compliant
            return out

    rollout = Rollout(door_task, AnomalyDetector())
    rollout.resume()
    segment = rollout.run(WatchTurn())
    assert door_task.outcome().outcome == "success"
    threshold = door_task.contact_sensor.threshold_n
    assert max(forces) < threshold, max(forces)
    assert not any(t.observed.contact for t in segment.transitions if t.phase == "turn")
