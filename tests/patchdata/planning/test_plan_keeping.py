"""Plan.keeping: the one 'keep the grasp of the plan' filter of the full-demo recorder and the DMP condition."""

from __future__ import annotations

import numpy as np

from patchdata.geometry import Pose
from patchdata.planning.plan import Plan, Waypoint


def _plan(phases):
    pose = Pose.of(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))
    wps = tuple(Waypoint(i, p, np.zeros(7), pose, 1.0, np.zeros(8), pose, False) for i, p in enumerate(phases))
    return Plan("shape-insertion-v0", np.zeros(7), pose, wps, 0.1, grasp={"place_yaw_rad": 0.5})


def test_only_the_named_phases_stay_in_order_and_the_rest_of_the_plan_is_kept():
    plan = _plan(["approach", "descend", "grasp", "lift", "transfer", "insert"])
    kept = plan.keeping(("approach", "descend", "grasp", "lift"))
    assert [wp.phase for wp in kept.waypoints] == ["approach", "descend", "grasp", "lift"]
    assert [wp.index for wp in kept.waypoints] == [0, 1, 2, 3]
    assert kept.grasp == plan.grasp and kept.task == plan.task and plan.waypoints[4].phase == "transfer"
