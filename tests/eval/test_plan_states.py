"""The states the hybrid checks along a plan: the waypoints' start states and the path between."""

from __future__ import annotations

import numpy as np

from eval.hybrid import PATH_STEP_M, plan_states
from patchdata.geometry import Pose, quat_angle, yaw_quat
from patchdata.planning.plan import Plan, Waypoint


def _plan() -> Plan:
    start = Pose.of(np.array([0.0, 0.0, 0.10]), yaw_quat(0.0))
    targets = [(np.array([0.0, 0.0, 0.07]), 0.0, False), (np.array([0.0, 0.03, 0.07]), 0.6, False), (np.array([0.0, 0.03, 0.05]), 0.6, True)]
    wps = tuple(
        Waypoint(
            index=i,
            phase="insert",
            q=np.zeros(7),
            target=Pose.of(p, yaw_quat(y)),
            gripper=1.0,
            action=np.array([float(i), 0, 0, 0, 0, 0, 0]),
            expected=Pose.of(p, yaw_quat(y)),
            contact=c,
        )
        for i, (p, y, c) in enumerate(targets)
    )
    return Plan(task="test", q_start=np.zeros(7), start=start, waypoints=wps, planning_time_s=0.0)


def test_without_a_step_the_states_are_the_transitions_starts():
    plan = _plan()
    states = plan_states(plan)
    assert states.transition.tolist() == [0, 1, 2]
    np.testing.assert_allclose(states.pos, [[0, 0, 0.10], [0, 0, 0.07], [0, 0.03, 0.07]])
    assert states.contact.tolist() == [0.0, 0.0, 0.0]  # the third transition starts where the second ends: no contact predicted
    np.testing.assert_allclose(states.action[:, 0], [0, 1, 2])


def test_the_path_is_checked_every_step_between_waypoints():
    plan = _plan()
    states = plan_states(plan, PATH_STEP_M)
    # 3 cm, 3 cm and 2 cm at 2 mm: 15 + 15 + 10 states, in order, each transition's first its start
    assert np.bincount(states.transition).tolist() == [15, 15, 10]
    assert np.all(np.diff(states.transition) >= 0)
    gaps = np.linalg.norm(np.diff(states.pos, axis=0), axis=1)
    assert gaps.max() <= PATH_STEP_M + 1e-12
    firsts = [int(np.flatnonzero(states.transition == i)[0]) for i in range(3)]
    np.testing.assert_allclose(states.pos[firsts], plan_states(plan).pos)
    # the orientation turns smoothly (slerp) along the second transition, and only there
    second = states.quat[states.transition == 1]
    angles = [quat_angle(second[0], q) for q in second]
    assert np.all(np.diff(angles) > 0) and 0.55 < angles[-1] < 0.6
    assert all(quat_angle(q, yaw_quat(0.6)) < 1e-9 for q in states.quat[states.transition == 2])
