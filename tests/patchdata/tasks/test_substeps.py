"""The lean substep loop computes robosuite's own numbers: the same physics, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from patchdata import speed

FIELDS = ("qpos", "qvel", "act", "ctrl", "qacc_warmstart", "qfrc_actuator")


def _trace(task, trial: int, settings) -> list:
    """Every MuJoCo state, the arm controller's torques and the env counters over a scripted motion
    that closes the gripper and pushes the hand into the board."""
    with speed.using(settings):
        task.reset(trial=trial, seed=4)
        d = task.sim.data._data
        out = []
        for step in range(36):
            action = task.hold_action(gripper=1.0 if 8 <= step < 20 else -1.0)
            action[:3] = [0.004, -0.002, -0.012 if step < 24 else 0.01]
            task.step(action)
            arm = task.robot.part_controllers["right"]
            layout = (arm.mass_matrix.flags["C_CONTIGUOUS"], arm.mass_matrix.flags["F_CONTIGUOUS"], arm.J_full.flags["C_CONTIGUOUS"])
            out.append(
                [np.array(getattr(d, f)) for f in FIELDS]
                + [np.array(arm.torques), np.array(arm.joint_pos), np.array(arm.mass_matrix), layout, task.env.timestep, task.env.cur_time]
            )
    return out


@pytest.fixture(scope="module")
def door_task():
    from patchdata.tasks import make

    task = make("door-opening", camera_height=16, camera_width=16)
    yield task
    task.close()


@pytest.mark.parametrize("fixture", ["insertion_task", "door_task"])
def test_lean_substeps_reproduce_robosuite_bit_for_bit(fixture, request):
    task = request.getfixturevalue(fixture)
    assert task._substeps.applies()
    reference, lean = _trace(task, 3, speed.REFERENCE), _trace(task, 3, speed.SHIPPED)
    for step, (a, b) in enumerate(zip(reference, lean)):
        for name, x, y in zip((*FIELDS, "torques", "joint_pos", "mass_matrix", "array layout", "timestep", "cur_time"), a, b):
            assert np.array_equal(x, y), f"step {step}: {name} differs"
