"""The door-opening scene: placements, cameras, the curved true handle against the planner's
bar, and a scripted pull that really opens the door (real physics, no mocks)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from patchdata.geometry import quat_angle
from patchdata.tasks import door_opening as door
from patchdata.tasks.base import CAMERAS

HEIGHT, WIDTH = 96, 128
SCENE_CAMERAS = tuple(c for c in CAMERAS if c != "wrist")


@pytest.fixture(scope="module")
def door_task():
    """One door task for the whole module (building one takes seconds)."""
    from patchdata.tasks import make

    task = make("door-opening", camera_height=HEIGHT, camera_width=WIDTH)
    yield task
    task.close()


def test_loads_through_the_registry(door_task):
    assert isinstance(door_task, door.DoorOpeningTask)
    assert door_task.task_id == "door-opening-v0"
    assert door_task.n_trials == len(door.TRIAL_PLACEMENTS) == 10
    obs = door_task.reset(trial=0, seed=0)
    assert set(door_task.true_objects()) == {"handle/door"}
    assert set(obs.objects) == {"handle/door"}
    lines = [door_task.describe_trial(i) for i in range(door_task.n_trials)]
    assert len(set(lines)) == 10 and all("\n" not in line and line.startswith(f"trial {i}:") for i, line in enumerate(lines))


def test_reset_is_deterministic_and_trials_differ(door_task):
    door_task.reset(trial=3, seed=5)
    first = door_task.simulator_state()
    handle = door_task.handle_pose()
    for _ in range(5):
        door_task.step(door_task.hold_action())
    door_task.reset(trial=3, seed=5)
    np.testing.assert_array_equal(door_task.simulator_state(), first)
    assert np.allclose(door_task.handle_pose().position, handle.position, atol=1e-12)

    poses = []
    for trial in range(door_task.n_trials):
        door_task.reset(trial=trial, seed=0)
        poses.append(door_task.handle_pose())
    for i in range(len(poses)):
        for j in range(i + 1, len(poses)):
            moved = np.linalg.norm(poses[i].position - poses[j].position)
            turned = quat_angle(np.array(poses[i].quat), np.array(poses[j].quat))
            assert moved > 0.005 or turned > math.radians(2.0), (i, j)


def test_seed_jitter_is_small(door_task):
    door_task.reset(trial=0, seed=1)
    a = door_task.handle_pose()
    door_task.reset(trial=0, seed=2)
    b = door_task.handle_pose()
    assert 0.0 < np.linalg.norm(a.position - b.position) < 0.02
    assert quat_angle(np.array(a.quat), np.array(b.quat)) < math.radians(2.5)


def test_handle_is_where_the_placement_puts_it(door_task):
    for trial in (0, 9):
        door_task.reset(trial=trial, seed=0)
        point, axis = door_task.hinge_axis()
        np.testing.assert_allclose(axis, [0.0, 0.0, 1.0], atol=1e-9)
        nominal = door.TRIAL_PLACEMENTS[trial].hinge_xy()
        assert np.linalg.norm(point[:2] - nominal) < door.SEED_JITTER_M * math.sqrt(2) + 1e-9
        handle = door_task.handle_pose()
        # the handle frame's x points out of the door's front face, towards the robot's midline
        out = handle.rotation.apply([1.0, 0.0, 0.0])
        assert out[1] < -0.9
        # rosette: HANDLE_FROM_HINGE along the panel, at 1.02 m
        horizontal = np.linalg.norm((handle.position - point)[:2])
        assert abs(horizontal - math.hypot(door.HANDLE_FROM_HINGE, door.DOOR_THICKNESS / 2)) < 1e-6
        assert abs(handle.position[2] - (door.TABLE_TOP_Z + door.DOOR_BOTTOM_GAP + door.HANDLE_HEIGHT)) < 1e-6


def test_perception_sees_the_handle_with_error(door_task):
    obs = door_task.reset(trial=0, seed=0)
    true = door_task.handle_pose()
    seen = obs.objects["handle/door"]
    error = np.linalg.norm(seen.position - true.position)
    assert 1e-4 < error < 0.04


def test_cameras_render_upright_images_of_the_handle(door_task):
    door_task.reset(trial=0, seed=0)
    # a point on the brass lever, between the neck and the grasp
    lever = door_task.handle_pose().transform(door.lever_point(0.04)[0])[0]
    # the two scene cameras; the wrist camera looks down at the table from the start pose
    # (the conformance test checks that it renders)
    for camera in SCENE_CAMERAS:
        image = door_task.render(camera)
        assert image.shape == (HEIGHT, WIDTH, 3)
        assert image.dtype == np.uint8
        assert image.std() > 10, f"{camera} image is blank"
        row, col = door_task.cameras.project(camera, lever)
        assert 2 <= row < HEIGHT - 2 and 2 <= col < WIDTH - 2, f"{camera}: handle out of view"

        def brass(img: np.ndarray) -> float:
            """Largest red-minus-blue (brass shows as high) in a 5 x 5 patch at the handle."""
            patch = img[row - 2 : row + 3, col - 2 : col + 3].astype(float).reshape(-1, 3)
            return float((patch[:, 0] - patch[:, 2]).max())

        assert brass(image) > 60, f"{camera}: handle not where the projection says"
        assert brass(image[::-1]) < brass(image), f"{camera}: image is upside down"


def test_holding_still_keeps_the_door_closed(door_task):
    door_task.reset(trial=0, seed=0)
    for _ in range(30):
        door_task.step(door_task.hold_action())
    assert abs(door_task.hinge_angle()) < math.radians(0.5)
    outcome = door_task.outcome()
    assert (outcome.outcome, outcome.reason) == ("failure", "door_closed")
    assert outcome.details["success_angle_deg"] == pytest.approx(math.degrees(door.SUCCESS_ANGLE), abs=0.01)


def test_planner_model_predicts_the_true_door_arc(door_task):
    """The model's hinge, applied to the true handle pose, is the simulated hinge: turning the
    door in the simulator moves the handle exactly along the model's SE(3) arc."""
    door_task.reset(trial=7, seed=0)
    model = door.planner_handle_model()
    handle = door_task.handle_pose()
    point, axis = model.hinge(handle)
    true_point, true_axis = door_task.hinge_axis()
    np.testing.assert_allclose(axis, true_axis, atol=1e-9)
    np.testing.assert_allclose(point, true_point, atol=1e-9)
    sim = door_task.sim
    try:
        sim.data.qpos[door_task.env.hinge_qpos_addr] = door.PLAN_OPEN_ANGLE
        sim.forward()
        predicted = model.opened(handle, handle, door.PLAN_OPEN_ANGLE)
        actual = door_task.handle_pose()
        np.testing.assert_allclose(predicted.position, actual.position, atol=1e-9)
        assert quat_angle(np.array(predicted.quat), np.array(actual.quat)) < 1e-9
        assert door_task.outcome().outcome == "success"
    finally:
        door_task.reset(trial=7, seed=0)


def test_true_handle_is_curved_and_differs_from_the_planner_bar(door_task):
    model = door.planner_handle_model()
    centre = model.bar_in_handle.position
    hx, hy, hz = model.bar_half_size
    # the bar is one straight box along the handle frame's y axis
    assert hy > 5 * max(hx, hz)
    points = door.lever_centerline()
    # the true lever's axis leaves the bar's straight axis by centimetres ...
    off_axis = np.abs(points[:, 2] - centre[2])
    assert off_axis.max() > 0.015
    # ... it turns: the segment directions change by tens of degrees along the lever
    directions = np.diff(points, axis=0)
    tilts = np.degrees(np.arctan2(directions[:, 2], directions[:, 1]))
    assert tilts.min() < -30.0 and tilts.max() > 30.0
    # and where the planner grasps, the lever is tilted and off the bar's centre line
    grasp_y = model.grasp_in_handle.pos[1]
    lever_at_grasp, tilt = door.lever_point(grasp_y)
    assert math.degrees(tilt) > 15.0
    assert abs(lever_at_grasp[2] - model.grasp_in_handle.pos[2]) > 0.001
    assert quat_angle(np.array(door.true_grasp_in_handle().quat), np.array(model.grasp_in_handle.quat)) > math.radians(15.0)
    # in the simulator the handle is capsules, a cylinder and a ball: the only box is the panel
    import mujoco

    sim_model = door_task.sim.model._model
    colliding = [g for g in range(sim_model.ngeom) if sim_model.geom_bodyid[g] == door_task.env.door_body_id and sim_model.geom_contype[g]]
    names = {sim_model.geom(g).name: int(sim_model.geom_type[g]) for g in colliding}
    lever = [n for n, kind in names.items() if "lever" in n and kind == mujoco.mjtGeom.mjGEOM_CAPSULE]
    assert len(lever) == door.ARC_SEGMENTS + door.CURL_SEGMENTS
    boxes = [n for n, kind in names.items() if kind == mujoco.mjtGeom.mjGEOM_BOX]
    assert boxes == ["door_panel"]


def grasp_true_handle(task, trial: int):
    """Reset ``trial``, reach the true lever sideways and close the gripper on it (move_to
    steps on the true state); returns the grasp pose."""
    from patchdata.motion import move_to, set_gripper

    task.reset(trial=trial, seed=0)
    grasp = task.true_grasp_pose()
    quat = np.array(grasp.quat)
    pre = grasp.position - 0.10 * grasp.rotation.apply([0.0, 0.0, 1.0])
    start = task.eef_pose()
    turn = Slerp([0.0, 1.0], Rotation.concatenate([start.rotation, grasp.rotation]))
    for k in range(1, 9):
        move_to(task, start.position + k / 8 * (pre - start.position), turn(k / 8).as_quat(), -1.0, max_steps=6)
    assert move_to(task, pre, quat, -1.0, max_steps=60)
    assert move_to(task, grasp.position, quat, -1.0, step_m=0.01, max_steps=60)
    set_gripper(task, 1.0, steps=15)
    assert 0.012 < task.gripper_width() < 0.03, "the fingers should close on the 16 mm lever"
    return grasp


def open_with_true_handle(task, trial: int) -> None:
    """Scripted pull on the true state: grasp the lever and pull the door along its true arc
    to PLAN_OPEN_ANGLE with move_to steps."""
    from patchdata.motion import move_to

    grasp = grasp_true_handle(task, trial)
    point, axis = task.hinge_axis()
    for k in range(1, 21):
        target = door.rotate_about_axis(grasp, point, axis, door.PLAN_OPEN_ANGLE * k / 20)
        move_to(task, target.position, np.array(target.quat), 1.0, step_m=0.01, tol_m=0.004, max_steps=15)
    for _ in range(10):
        task.step(task.hold_action(1.0))


@pytest.mark.slow
@pytest.mark.parametrize("trial", [0, 9])
def test_panda_pulls_the_door_open_by_the_true_handle(door_task, trial):
    open_with_true_handle(door_task, trial)
    outcome = door_task.outcome()
    assert (outcome.outcome, outcome.reason) == ("success", "door_open"), outcome
    assert door_task.hinge_angle() > door.SUCCESS_ANGLE + math.radians(5.0)
    # the hand still holds the lever: the fingers did not close on nothing
    assert door_task.gripper_width() > 0.012


def test_arm_is_compliant_while_the_gripper_holds(door_task):
    """Stiff OSC with the gripper open; the holding impedance from the first closing command
    until the fingers have let go; then stiff again, from where the hand is."""
    door_task.reset(trial=0, seed=0)
    assert door_task.holding_impedance == door.HOLDING_IMPEDANCE
    assert door.HOLDING_IMPEDANCE.translational_stiffness == 200.0 and door.HOLDING_IMPEDANCE.rotational_stiffness == 20.0
    assert not door_task.arm_compliant
    door_task.step(door_task.hold_action(-1.0))
    assert not door_task.arm_compliant
    for _ in range(15):
        door_task.step(door_task.hold_action(1.0))
        assert door_task.arm_compliant
    assert door_task.gripper_width() < door.RELEASED_WIDTH_M
    opened_at = None
    for i in range(20):
        door_task.step(door_task.hold_action(-1.0))
        if not door_task.arm_compliant and opened_at is None:
            opened_at = i
            assert door_task.gripper_width() >= door.RELEASED_WIDTH_M
            # the stiff controller starts from the measured hand (the action's zero step added)
            assert np.linalg.norm(door_task.commanded_position() - door_task.eef_pose().position) < 0.003
    assert opened_at is not None and opened_at > 0, "compliant until the fingers are open"
    # a new episode starts stiff
    door_task.reset(trial=0, seed=0)
    assert not door_task.arm_compliant


def _holding_force(task, trial: int, lift_m: float) -> np.ndarray:
    """Grasp the true lever, command the hand ``lift_m`` up (the hinge holds the door
    vertically) and return the settled external wrist force."""
    grasp_true_handle(task, trial)
    action = task.hold_action(1.0)
    action[:3] = [0.0, 0.0, lift_m]
    task.step(action)
    forces = []
    for _ in range(40):
        forces.append(task.step(task.hold_action(1.0)).force)
    return np.mean(forces[-10:], axis=0)


@pytest.mark.slow
def test_holding_stiffness_is_the_holding_impedance(door_task):
    """While holding, the hand is a 200 N/m spring: a 1 cm offset of the commanded hand pulls
    with about 2 N (in series with the finger servos); robosuite's OSC pulls with far more."""
    lift = 0.01
    try:
        soft = _holding_force(door_task, 0, lift)
        door_task.holding_impedance = None
        stiff = _holding_force(door_task, 0, lift)
    finally:
        door_task.holding_impedance = door.HOLDING_IMPEDANCE
        door_task.reset(trial=0, seed=0)
    k = door.HOLDING_IMPEDANCE.translational_stiffness
    assert 0.6 * k * lift < soft[2] < 1.1 * k * lift, soft
    assert stiff[2] > 4 * soft[2], (soft, stiff)
    assert stiff[2] > door_task.contact_sensor.threshold_n > soft[2]


def test_hand_load_compensation_holds_with_the_hand_turned_sideways(door_task):
    """The contact sensor is calibrated with the hand pointing down; turned 90 degrees to the
    door's pre-grasp pose in free space it still reads no external force (the hand's weight
    is compensated in the world frame, where it does not turn)."""
    from patchdata.motion import move_to

    door_task.reset(trial=0, seed=0)
    grasp = door_task.true_grasp_pose()
    pre = grasp.position - 0.10 * grasp.rotation.apply([0.0, 0.0, 1.0])
    start = door_task.eef_pose()
    turn = Slerp([0.0, 1.0], Rotation.concatenate([start.rotation, grasp.rotation]))
    for k in range(1, 9):
        move_to(door_task, start.position + k / 8 * (pre - start.position), turn(k / 8).as_quat(), -1.0, max_steps=6)
    move_to(door_task, pre, np.array(grasp.quat), -1.0, max_steps=60)
    tilt = quat_angle(np.array(door_task.eef_pose().quat), np.array(start.quat))
    assert tilt > math.radians(80.0)
    forces = [np.linalg.norm(door_task.step(door_task.hold_action()).force) for _ in range(10)]
    assert max(forces) < 1.0, forces
    assert not door_task.observe().contact
