"""The outcome classifier on constructed states, analytically and in the simulation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from patchdata.geometry import Pose, quat_wxyz
from patchdata.tasks import board
from patchdata.tasks.outcome import Outcome, classify_door, classify_insertion
from patchdata.tasks.shape_insertion import PIECE_HALF_Z

BOARD = Pose.of([0.0, 0.0, 0.8])
SURFACE = 0.8 + board.BOARD_HEIGHT
FLOOR = 0.8 + board.BASE_THICKNESS


def slot(shape: str) -> Pose:
    x, y = board.cell_center(shape)
    return Pose.of([x, y, SURFACE])


@pytest.mark.parametrize("shape", board.SHAPES)
def test_fully_in(shape):
    s = slot(shape)
    piece = Pose.of([s.pos[0] + 0.001, s.pos[1] - 0.001, FLOOR])
    out = classify_insertion(shape, piece, s, BOARD)
    assert (out.outcome, out.reason) == ("success", "seated")


@pytest.mark.parametrize("shape", board.SHAPES)
def test_tilted_on_the_edge(shape):
    s = slot(shape)
    spec = board.PIECES[shape]
    tilt = math.radians(25)
    # one edge rests on the slot floor inside the hole, the other on the board rim
    rot = Rotation.from_euler("y", tilt)
    centre = np.array(s.pos) + [spec.half_x * 0.6, 0.0, -board.SLOT_DEPTH / 2]
    out = classify_insertion(shape, Pose.of(centre, rot.as_quat()), s, BOARD)
    assert (out.outcome, out.reason) == ("partial", "tilted_on_edge")
    assert 0 < out.details["fraction_in_slot"] < 1


@pytest.mark.parametrize("shape", board.SHAPES)
def test_beside_the_slot(shape):
    s = slot(shape)
    piece = Pose.of([s.pos[0] + 0.008, s.pos[1], SURFACE])
    out = classify_insertion(shape, piece, s, BOARD)
    assert (out.outcome, out.reason) == ("failure", "not_in_slot")


def test_off_the_board():
    s = slot("circle")
    out = classify_insertion("circle", Pose.of([0.3, 0.3, 0.8]), s, BOARD)
    assert (out.outcome, out.reason) == ("failure", "off_board")


def test_obstacle_hit_is_a_failure_even_if_seated():
    s = slot("square")
    out = classify_insertion("square", Pose.of([s.pos[0], s.pos[1], FLOOR]), s, BOARD, hit_obstacle=True)
    assert (out.outcome, out.reason) == ("failure", "hit_obstacle")


def test_level_but_jammed_high_is_partial():
    s = slot("rectangle")
    out = classify_insertion("rectangle", Pose.of([s.pos[0], s.pos[1], FLOOR + 0.006]), s, BOARD)
    assert (out.outcome, out.reason) == ("partial", "not_fully_seated")


def test_outcome_rejects_unknown_label():
    with pytest.raises(ValueError):
        Outcome("maybe", "x", {})


def test_door_outcomes():
    assert classify_door(0.5, 0.35).outcome == "success"
    assert classify_door(0.15, 0.35).outcome == "partial"
    assert classify_door(0.0, 0.35).outcome == "failure"


def _place_piece(task, pos, quat_xyzw):
    joint = task.env.piece_joint[task.trial.shape]
    body_offset = Rotation.from_quat(quat_xyzw).apply([0, 0, PIECE_HALF_Z])
    task.sim.data.set_joint_qpos(joint, np.concatenate([np.asarray(pos) + body_offset, quat_wxyz(quat_xyzw)]))
    task.sim.data.set_joint_qvel(joint, np.zeros(6))
    task.sim.forward()
    for _ in range(20):
        task.step(task.hold_action())


def test_physics_agrees_with_constructed_states(insertion_task):
    task = insertion_task
    task.reset(trial=0, seed=0)  # rectangle into its slot
    s = task.slot_pose("rectangle")
    _place_piece(task, [s.pos[0], s.pos[1], FLOOR + 0.0005], [0, 0, 0, 1])
    assert task.outcome().outcome == "success"
    # dropped half over the rim: it tips in and rests on the edge
    _place_piece(task, [s.pos[0] + 0.011, s.pos[1], SURFACE + 0.001], [0, 0, 0, 1])
    out = task.outcome()
    assert (out.outcome, out.reason) == ("partial", "tilted_on_edge"), out
    # flat on a filled cell
    x, y = board.cell_center("heart")
    _place_piece(task, [x, y, SURFACE + 0.001], [0, 0, 0, 1])
    assert task.outcome().reason == "not_in_slot"
