"""Reviewed takes: what lets the rollout loop put a task back exactly and hold back what a take logs.

A controller whose ``review`` attribute is true (a person demonstrating,
:mod:`patchdata.experts.teleop`) runs as a *take* (:meth:`patchdata.rollout.Rollout.run`):
the loop captures the task's state (:class:`TaskCheckpoint`) and sends everything the take
logs to a :class:`BufferedSink` instead of the episode writer. On *accept* the buffer is
replayed into the writer; on *discard* or *redo* it is dropped and the checkpoint restored.

Usage::

    checkpoint = TaskCheckpoint.capture(task)
    buffer = BufferedSink()
    buffer.write_phase(0, "expert_skill")       # kept, not written
    checkpoint.restore(task)                    # back where it was
    buffer.replay(writer)                       # or written, in order
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from patchdata.tasks.base import Task


_MJDATA_ARRAYS = (
    "qpos",
    "qvel",
    "act",
    "ctrl",
    "qacc",
    "qacc_warmstart",
    "qfrc_applied",
    "xfrc_applied",
    "mocap_pos",
    "mocap_quat",
    "userdata",
    "plugin_state",
)
"""The MjData fields that, with ``time``, determine what the next ``mj_step`` does."""


class TaskCheckpoint:
    """A task's state at one moment, to put it back there exactly (redoing a take).

    It holds the MuJoCo state, the task's own scalar and array attributes (the setpoint, the
    perception step counter, flags such as ``hit_obstacle``), robosuite's gripper command
    state and its step counters; restoring it makes the following steps identical to the
    ones that followed the capture.

    Usage::

        checkpoint = TaskCheckpoint.capture(task)
        ...                                   # step the task
        checkpoint.restore(task)              # back where it was
    """

    def __init__(
        self, data: dict[str, np.ndarray], time_s: float, attributes: dict[str, Any], grippers: list[np.ndarray | None], env_counters: dict[str, Any]
    ) -> None:
        self.data = data
        self.time_s = time_s
        self.attributes = attributes
        self.grippers = grippers
        self.env_counters = env_counters

    @staticmethod
    def _grippers(task: "Task") -> list:
        return [robot.gripper[arm] for robot in task.env.robots for arm in robot.arms]

    @classmethod
    def capture(cls, task: "Task") -> "TaskCheckpoint":
        """The task's state now."""
        data = task.sim.data._data
        arrays = {name: np.array(getattr(data, name), copy=True) for name in _MJDATA_ARRAYS}
        attributes = {
            k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in vars(task).items() if isinstance(v, (bool, int, float, np.ndarray, np.generic))
        }
        grippers = [None if getattr(g, "current_action", None) is None else np.array(g.current_action, copy=True) for g in cls._grippers(task)]
        env_counters = {k: getattr(task.env, k) for k in ("timestep", "cur_time") if hasattr(task.env, k)}
        return cls(arrays, float(data.time), attributes, grippers, env_counters)

    def restore(self, task: "Task") -> None:
        """Put ``task`` back into the captured state."""
        import mujoco

        data = task.sim.data._data
        for name, value in self.data.items():
            getattr(data, name)[...] = value
        data.time = self.time_s
        mujoco.mj_forward(task.sim.model._model, data)
        for key, value in self.attributes.items():
            setattr(task, key, value.copy() if isinstance(value, np.ndarray) else value)
        for gripper, action in zip(self._grippers(task), self.grippers):
            if action is not None:
                gripper.current_action = action.copy()
        for key, value in self.env_counters.items():
            setattr(task.env, key, value)


class BufferedSink:
    """An episode sink that keeps every write until it is replayed into the real one."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, tuple, dict]] = []

    def __getattr__(self, name: str):
        if not name.startswith("write_"):
            raise AttributeError(name)

        def record(*args, **kwargs) -> None:
            self.calls.append((name, args, kwargs))

        return record

    def replay(self, sink) -> None:
        """Write everything kept into ``sink``, in order."""
        for name, args, kwargs in self.calls:
            getattr(sink, name)(*args, **kwargs)
        self.calls = []
