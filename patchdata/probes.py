"""The open-loop insertion probe: the failure the method exists to patch.

A top-down pick-and-place with no feedback: grasp the knob where the piece is believed to
be, carry it above the slot, lower it, release. Run with the perceived poses it shows what
perception error does to an inaccurate-model plan; run with the true poses it shows that the
same motion works when the model is right (DESIGN section 3).

Usage::

    task = make("shape-insertion")
    task.reset(trial=0, seed=0)
    result = open_loop_insertion(task, poses="perceived")
    result.outcome.outcome      # usually 'partial' or 'failure'
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from patchdata.geometry import Pose
from patchdata.motion import StepHook, move_to, set_gripper
from patchdata.tasks import board
from patchdata.tasks.base import Observation, down_quat
from patchdata.tasks.outcome import Outcome
from patchdata.tasks.shape_insertion import ShapeInsertionTask

GRASP_DEPTH = 0.014
"""How far below the knob's top the grip site closes (fingertips stay above the piece)."""
CARRY_CLEARANCE = 0.06
"""Height of the piece's bottom above the highest thing it must pass over while carried."""
RELEASE_HEIGHT = 0.003
"""The gripper lowers the piece until its bottom is this far below the board surface."""


@dataclass(frozen=True)
class ProbeResult:
    """What one probe run did and how it ended."""

    poses: str
    outcome: Outcome
    steps: int
    grasped: bool
    stopped: bool = False
    """Whether ``stop`` ended the probe during the placement (before the release)."""


class _Stop(Exception):
    pass


def open_loop_insertion(
    task: ShapeInsertionTask,
    poses: str = "perceived",
    on_step: StepHook | None = None,
    stop: Callable[[Observation], bool] | None = None,
) -> ProbeResult:
    """Run the open-loop pick-and-place on the current trial with ``perceived`` or ``true`` poses.

    ``stop``, if given, is asked after every step of the placement descent; when it returns
    True the probe ends there, piece still in hand (a failure state for an expert to take
    over from).
    """
    if poses not in ("perceived", "true"):
        raise ValueError(f"poses must be 'perceived' or 'true', got {poses!r}")
    shape = task.trial.shape
    objects = task.observe().objects if poses == "perceived" else task.true_objects()
    piece: Pose = objects[f"piece/{shape}"]
    slot: Pose = objects[f"slot/{shape}"]
    counter = {"steps": 0}

    def hook(action, obs):
        counter["steps"] += 1
        if on_step is not None:
            on_step(action, obs)

    grip_above_bottom = board.PIECE_THICKNESS + board.KNOB_HEIGHT - GRASP_DEPTH
    surface_z = task.board_pose().position[2] + board.BOARD_HEIGHT
    obstacle_top = surface_z
    if "obstacle/box" in objects:
        obstacle_top = objects["obstacle/box"].position[2] + board.OBSTACLE_SIZE[2] / 2
    carry_z = max(surface_z, obstacle_top) + CARRY_CLEARANCE + grip_above_bottom

    grasp_quat = down_quat(piece.yaw)
    place_quat = down_quat(slot.yaw)
    grasp = piece.position + np.array([0.0, 0.0, grip_above_bottom])
    move_to(task, grasp + [0, 0, 0.08], grasp_quat, -1.0, on_step=hook)
    move_to(task, grasp, grasp_quat, -1.0, step_m=0.008, on_step=hook)
    set_gripper(task, 1.0, on_step=hook)
    move_to(task, [grasp[0], grasp[1], carry_z], grasp_quat, 1.0, on_step=hook)
    grasped = task.piece_pose(shape).position[2] > surface_z + 0.02
    above = np.array([slot.position[0], slot.position[1], carry_z])
    move_to(task, above, place_quat, 1.0, on_step=hook)
    place = np.array([slot.position[0], slot.position[1], slot.position[2] - RELEASE_HEIGHT + grip_above_bottom])

    def descend_hook(action, obs):
        hook(action, obs)
        if stop is not None and stop(obs):
            raise _Stop

    try:
        move_to(task, place, place_quat, 1.0, step_m=0.006, max_steps=80, on_step=descend_hook)
    except _Stop:
        return ProbeResult(poses, task.outcome(), counter["steps"], grasped, stopped=True)
    set_gripper(task, -1.0, on_step=hook)
    move_to(task, place + [0, 0, 0.06], place_quat, -1.0, max_steps=60, on_step=hook)
    return ProbeResult(poses, task.outcome(), counter["steps"], grasped)
