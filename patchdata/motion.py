"""Cartesian motion primitives on a task: reach a pose, open or close the gripper.

Every primitive sends ordinary task actions (translation + target orientation + gripper),
so what it does can be logged, replayed and learned from like any other action.

Usage::

    from patchdata.motion import move_to, set_gripper
    move_to(task, target_pos, down_quat(0.0), gripper=-1.0)
    set_gripper(task, 1.0)
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from patchdata.geometry import quat_angle, step_toward
from patchdata.tasks.base import Observation, Task

StepHook = Callable[[np.ndarray, Observation], None]


def move_to(
    task: Task,
    pos: np.ndarray,
    quat: np.ndarray,
    gripper: float,
    step_m: float = 0.015,
    tol_m: float = 0.002,
    tol_rad: float = 0.03,
    max_steps: int = 200,
    on_step: StepHook | None = None,
) -> bool:
    """Walk the commanded pose to ``pos``/``quat`` in steps of at most ``step_m``.

    Returns whether the measured end effector reached the pose within tolerance before
    ``max_steps`` control steps.
    """
    pos = np.asarray(pos, dtype=float)
    for _ in range(max_steps):
        current = task.eef_pose()
        if np.linalg.norm(pos - current.position) <= tol_m and quat_angle(np.array(current.quat), quat) <= tol_rad:
            return True
        action = np.concatenate([step_toward(pos, task.commanded_position(), step_m), quat, [gripper]])
        obs = task.step(action)
        if on_step is not None:
            on_step(action, obs)
    return False


def set_gripper(task: Task, gripper: float, steps: int = 12, on_step: StepHook | None = None) -> None:
    """Hold the current pose while the gripper opens (-1) or closes (+1)."""
    for _ in range(steps):
        action = task.hold_action(gripper)
        obs = task.step(action)
        if on_step is not None:
            on_step(action, obs)
