"""Run a plan on the true simulation, waypoint by waypoint, labelling every transition.

The plan is a controller (:class:`PlanExecutor`) on the one rollout loop
(:mod:`patchdata.rollout`). Each waypoint is reached through robosuite's operational-space controller with ordinary task
actions (translation towards the waypoint's target, clipped to the waypoint's ``step_m``, the
target orientation and the gripper command), until the grip site is within tolerance, the
motion stalls (something blocks it) or a step budget runs out. A waypoint that changes the
gripper command holds the pose while the gripper moves. Then the task is observed and the
detector labels the transition from the state before the waypoint to the observed one
against the plan's expected state and predicted contact.

Usage (one plan on its own, without an episode around it: :func:`patchdata.episode.execute_plan`)::

    from patchdata.anomaly import AnomalyDetector
    from patchdata.episode import execute_plan
    result = execute_plan(task, plan, AnomalyDetector())
    result.outcome.outcome, result.n_unexpected
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from patchdata.control import Checkpoint, Command, Controller
from patchdata.geometry import quat_angle, step_toward
from patchdata.planning.plan import Plan, Waypoint
from patchdata.tasks.base import Observation, Task
from patchdata.vocabulary import Phase
from patchdata.config import DictConfig


@dataclass(frozen=True)
class ExecutorConfig(DictConfig):
    """How waypoints are driven to."""

    tol_m: float = 0.002
    tol_rad: float = 0.03
    max_steps: int = 60
    """Step budget of one waypoint (3 s at 20 Hz)."""
    stall_steps: int = 6
    stall_m: float = 0.0005
    """A waypoint ends early once the grip site moved less than this over ``stall_steps``."""
    gripper_steps: int = 12
    stop_on_unexpected: bool = False
    """Stop at the first unexpected transition (the recorder's Algorithm 1) instead of
    running the whole plan (the pure-planner baseline)."""


class PlanExecutor(Controller):
    """The plan as a controller: drives to each waypoint, then reports a checkpoint.

    For each waypoint it walks the task's commanded pose towards the waypoint's target in
    steps of at most ``waypoint.step_m``, until the measured grip site is within tolerance,
    the motion stalls (the grip site stopped moving: something blocks it) or the step budget
    runs out; a waypoint that changes the gripper command first holds the pose for
    ``gripper_steps`` while the gripper moves. Then it returns a
    :class:`~patchdata.control.Checkpoint` so the rollout loop labels the transition.
    """

    def __init__(self, plan: Plan, config: ExecutorConfig | None = None, phase: str = Phase.PLAN) -> None:
        self.plan = plan
        self.config = config or ExecutorConfig()
        self.phase = phase
        self._index = 0
        self._gripper = -1.0
        self._history: list[np.ndarray] = []
        self._steps = 0
        self._hold = 0
        self._task: Task | None = None

    def start(self, task: Task, obs: Observation) -> None:
        """Begin at the plan's first waypoint."""
        self._task = task
        self._begin(0)

    def _begin(self, index: int) -> None:
        self._index = index
        self._history = []
        self._steps = 0
        if index < len(self.plan.waypoints):
            wp = self.plan.waypoints[index]
            self._hold = self.config.gripper_steps if wp.gripper != self._gripper else 0

    def _arrived(self, wp: Waypoint, obs: Observation) -> bool:
        cfg = self.config
        pos = np.asarray(obs.eef_pos, dtype=float)
        self._history.append(pos)
        if self._steps >= max(cfg.max_steps, self._hold):
            return True
        if self._steps < self._hold:
            return False
        if np.linalg.norm(wp.target.position - pos) <= cfg.tol_m and quat_angle(np.asarray(obs.eef_quat), np.array(wp.target.quat)) <= cfg.tol_rad:
            return True
        h = self._history
        return len(h) > cfg.stall_steps and np.linalg.norm(h[-1] - h[-1 - cfg.stall_steps]) < cfg.stall_m

    def act(self, obs: Observation, images: dict[str, np.ndarray]) -> Command | Checkpoint | None:
        """The next step towards the current waypoint, its checkpoint, or None at the end."""
        if self._index >= len(self.plan.waypoints):
            return None
        wp = self.plan.waypoints[self._index]
        if self._arrived(wp, obs):
            self._gripper = wp.gripper
            self._begin(self._index + 1)
            return Checkpoint(wp)
        delta = step_toward(wp.target.position, self._task.commanded_position(), wp.step_m)
        self._steps += 1
        return Command(np.concatenate([delta, np.array(wp.target.quat), [wp.gripper]]), self.phase, wp.index)
