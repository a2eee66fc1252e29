"""Human demonstrations through robosuite's keyboard and SpaceMouse devices.

The operator sees the scene in MuJoCo's passive viewer and drives the end effector; each
device reading becomes an ordinary task action (translation of at most 1 cm per step, the
current downward orientation turned by the device's yaw, the gripper toggle). Keys: the
robosuite keyboard layout (arrows and . ; move, o p yaw, space toggles the gripper),
plus ``m`` to mark the start of the skill segment and ``q`` to end the demonstration.

Needs a display (and, for the SpaceMouse, the ``hidapi`` package and the device);
:func:`check_device` says plainly what is missing.

Usage::

    problem = check_device("keyboard")
    if problem is None:
        for intended, segment in TeleopExpert(task, "keyboard").actions():
            task.step(noise.apply(intended))
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import numpy as np
from scipy.spatial.transform import Rotation

from patchdata.tasks.base import Task, down_quat, grip_yaw

MAX_STEP_M = 0.01


def check_device(device: str) -> str | None:
    """None if ``device`` can be used here, else one line saying what is missing."""
    if device not in ("keyboard", "spacemouse"):
        return f"unknown teleoperation device {device!r}; use keyboard or spacemouse"
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return f"the {device} expert needs a display to show the scene (DISPLAY is not set); record on a machine with a desktop, or use --expert scripted"
    if device == "spacemouse":
        try:
            import hid  # noqa: F401
        except ImportError:
            return "the spacemouse expert needs the hidapi package (pip install hidapi) and a connected 3Dconnexion SpaceMouse"
    return None


class TeleopExpert:
    """A human expert behind a robosuite input device."""

    def __init__(self, task: Task, device: str, max_steps: int = 2000) -> None:
        problem = check_device(device)
        if problem:
            raise RuntimeError(problem)
        from patchdata._runtime import import_robosuite

        import_robosuite()
        if device == "keyboard":
            from robosuite.devices import Keyboard

            self.device = Keyboard(env=task.env, pos_sensitivity=1.0, rot_sensitivity=1.0)
        else:
            from robosuite.devices import SpaceMouse

            self.device = SpaceMouse(env=task.env)
        self.task = task
        self.max_steps = max_steps
        self._segment = "reset"
        self._done = False
        from pynput.keyboard import Listener

        self._listener = Listener(on_press=self._on_press)
        self._listener.start()

    def _on_press(self, key) -> None:
        char = getattr(key, "char", None)
        if char == "m":
            self._segment = "skill"
        elif char == "q":
            self._done = True

    def actions(self) -> Iterator[tuple[np.ndarray, str]]:
        """Yield (intended action, segment) from the device until ``q`` or ``max_steps``."""
        import mujoco.viewer

        self.device.start_control()
        yaw = grip_yaw(np.array(self.task.eef_pose().quat))
        with mujoco.viewer.launch_passive(self.task.sim.model._model, self.task.sim.data._data) as viewer:
            for _ in range(self.max_steps):
                if self._done or not viewer.is_running():
                    break
                state = self.device.get_controller_state()
                dpos = np.clip(np.asarray(state["dpos"], dtype=float) * 75.0, -1.0, 1.0) * MAX_STEP_M
                yaw += float(np.clip(state["raw_drotation"][2] * 1.5, -1.0, 1.0)) * 0.05
                gripper = 1.0 if state["grasp"] else -1.0
                quat = Rotation.from_quat(down_quat(yaw)).as_quat()
                yield np.concatenate([dpos, quat, [gripper]]), self._segment
                viewer.sync()
        self._listener.stop()
