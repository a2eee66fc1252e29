"""The approximate model: robot kinematics, collisions, clearances, attached objects."""

from __future__ import annotations

import numpy as np
import pytest

from patchdata.geometry import Pose
from patchdata.planning.world_model import ObjectModel, Scene, Shape, WorldModel


@pytest.fixture(scope="module")
def empty_world() -> WorldModel:
    return WorldModel(Scene())


def test_kinematics_match_the_true_robot(insertion_task, empty_world):
    obs = insertion_task.reset(trial=0, seed=0)
    rng = np.random.default_rng(1)
    pose = empty_world.grip_pose(obs.joint_pos)
    assert np.allclose(pose.position, obs.eef_pos, atol=1e-6)
    assert abs(abs(np.dot(pose.quat, obs.eef_quat)) - 1.0) < 1e-9
    for _ in range(3):  # any configuration: compare with the simulator's own forward kinematics
        q = rng.uniform(empty_world.limits[:, 0], empty_world.limits[:, 1])
        sim = insertion_task.sim
        idx = insertion_task.robot._ref_joint_pos_indexes
        saved = sim.data.qpos[idx].copy()
        sim.data.qpos[idx] = q
        sim.forward()
        true = insertion_task.eef_pose().position
        sim.data.qpos[idx] = saved
        sim.forward()
        assert np.allclose(empty_world.grip_pose(q).position, true, atol=1e-6)


def test_home_is_free_and_a_box_at_the_hand_collides(empty_world):
    q = empty_world.home
    assert not empty_world.in_collision(q)
    hand = empty_world.grip_pose(q).position
    world = WorldModel(Scene(static=(Shape.box("block", (0.06, 0.06, 0.02), Pose.of(hand)),)))  # wider than the open fingers
    assert world.in_collision(q)
    assert world.penetrates(q)
    names = {c.geom2 for c in world.contacts(q)} | {c.geom1 for c in world.contacts(q)}
    assert "static/block" in names


def test_clearance_pads_a_shape_without_predicting_contact(empty_world):
    q = empty_world.home
    hand = empty_world.grip_pose(q).position
    # The fingertips reach about 1 cm below the grip site; a box top 1.5 cm below them.
    top = hand[2] - 0.0092 - 0.015
    centre = Pose.of([hand[0], hand[1], top - 0.02])
    bare = WorldModel(Scene(static=(Shape.box("b", (0.05, 0.05, 0.02), centre),)))
    padded = WorldModel(Scene(static=(Shape.box("b", (0.05, 0.05, 0.02), centre, clearance=0.03),)))
    assert not bare.in_collision(q)
    assert padded.in_collision(q)
    assert not padded.penetrates(q)


def test_an_attached_object_moves_with_the_hand_and_collides_with_the_world(empty_world):
    q = empty_world.home
    grip = empty_world.grip_pose(q)
    obj_pose = Pose.of(grip.position - [0.0, 0.0, 0.05])
    table_top = grip.position[2] - 0.12
    scene = Scene(
        static=(Shape.box("table", (0.3, 0.3, 0.02), Pose.of([grip.pos[0], grip.pos[1], table_top - 0.02])),),
        objects=(ObjectModel("block", obj_pose, (Shape.box("body", (0.01, 0.01, 0.01), Pose.of([0, 0, 0])),)),),
    )
    world = WorldModel(scene)
    assert not world.in_collision(q)
    world.attach("block", grip, fingers=0.01)
    assert np.allclose(world.held_pose(q).position, obj_pose.position, atol=1e-9)
    # Lower the hand by IK-free means: find a configuration 6 cm lower along a Jacobian step.
    from patchdata.planning.ik import solve_ik

    low = Pose.of(grip.position - [0.0, 0.0, 0.065], grip.quat)
    q_low = solve_ik(world, low, q, np.random.default_rng(0))
    assert q_low is not None
    held = world.held_pose(q_low)
    assert held.position[2] == pytest.approx(obj_pose.position[2] - 0.065, abs=1e-3)
    contacts = world.contacts(q_low)
    assert contacts and all("held/block/body" in (c.geom1, c.geom2) for c in contacts)
    placed = world.detach(q)
    assert placed is not None and world.held is None
    world.reset_objects()
    assert not world.in_collision(q)


def test_shapes_are_validated():
    with pytest.raises(ValueError, match="kind"):
        Shape("x", "sphere", (0.1,))
    with pytest.raises(ValueError, match="needs 3 sizes"):
        Shape("x", "box", (0.1, 0.1))
