"""Run a plan on the true simulation, waypoint by waypoint, labelling every transition.

Each waypoint is reached through robosuite's operational-space controller with ordinary task
actions (translation towards the waypoint's target, clipped to the waypoint's ``step_m``, the
target orientation and the gripper command), until the grip site is within tolerance, the
motion stalls (something blocks it) or a step budget runs out. A waypoint that changes the
gripper command holds the pose while the gripper moves. Then the task is observed and the
detector labels the transition from the state before the waypoint to the observed one
against the plan's expected state and predicted contact.

Usage::

    from patchdata.anomaly import AnomalyDetector
    from patchdata.planning.executor import execute_plan
    result = execute_plan(task, plan, AnomalyDetector())
    result.outcome.outcome, result.n_unexpected
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from patchdata.anomaly import AnomalyDetector, RobotState, Transition
from patchdata.geometry import Pose, quat_angle
from patchdata.planning.plan import Plan, Waypoint
from patchdata.tasks.base import Observation, Task
from patchdata.tasks.outcome import Outcome

StepHook = Callable[[np.ndarray, Observation], None]
TransitionHook = Callable[[Waypoint, Transition, Observation], None]


@dataclass(frozen=True)
class ExecutorConfig:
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


@dataclass(frozen=True)
class ExecutionResult:
    """What running a plan did."""

    transitions: tuple[Transition, ...]
    outcome: Outcome
    steps: int
    completed: bool
    stopped_at: int | None = None
    waypoint_steps: tuple[int, ...] = field(default_factory=tuple)

    @property
    def n_unexpected(self) -> int:
        """Number of unexpected transitions."""
        return sum(t.unexpected for t in self.transitions)

    @property
    def first_unexpected(self) -> Transition | None:
        """The first unexpected transition, if any."""
        return next((t for t in self.transitions if t.unexpected), None)


def drive_to(
    task: Task,
    target: Pose,
    gripper: float,
    step_m: float,
    config: ExecutorConfig,
    on_step: StepHook | None = None,
    hold_steps: int = 0,
) -> int:
    """Walk the task's commanded pose to ``target`` in steps of at most ``step_m``.

    Stops once the measured grip site is within tolerance, or the motion stalls (the grip
    site stopped moving: something blocks it), or after ``config.max_steps``; with
    ``hold_steps`` it keeps commanding the target at least that long (while the gripper
    moves). Returns the number of control steps.
    """
    quat = np.array(target.quat)
    goal = target.position
    history: list[np.ndarray] = []
    steps = 0
    budget = max(config.max_steps, hold_steps)
    while steps < budget:
        current = task.eef_pose()
        history.append(current.position)
        if steps >= hold_steps:
            if np.linalg.norm(goal - current.position) <= config.tol_m and quat_angle(np.array(current.quat), quat) <= config.tol_rad:
                break
            if len(history) > config.stall_steps and np.linalg.norm(history[-1] - history[-1 - config.stall_steps]) < config.stall_m:
                break
        remaining = goal - task.commanded_position()
        norm = float(np.linalg.norm(remaining))
        delta = remaining if norm <= step_m else remaining * (step_m / norm)
        action = np.concatenate([delta, quat, [gripper]])
        obs = task.step(action)
        steps += 1
        if on_step is not None:
            on_step(action, obs)
    return steps


def execute_plan(
    task: Task,
    plan: Plan,
    detector: AnomalyDetector | None = None,
    config: ExecutorConfig | None = None,
    on_step: StepHook | None = None,
    on_transition: TransitionHook | None = None,
) -> ExecutionResult:
    """Execute ``plan`` on ``task`` from its current state and label every transition."""
    cfg = config or ExecutorConfig()
    detector = detector or AnomalyDetector()
    obs = task.observe()
    state = RobotState.of(obs)
    gripper = -1.0
    transitions: list[Transition] = []
    per_wp: list[int] = []
    total = 0
    stopped = None
    for wp in plan.waypoints:
        hold = cfg.gripper_steps if wp.gripper != gripper else 0
        steps = drive_to(task, wp.target, wp.gripper, wp.step_m, cfg, on_step, hold_steps=hold)
        gripper = wp.gripper
        total += steps
        per_wp.append(steps)
        obs = task.observe()
        observed = RobotState.of(obs)
        expected = RobotState(wp.expected.position, np.array(wp.expected.quat), wp.contact)
        t = detector.label(state, expected, observed, action=wp.action, index=wp.index, phase=wp.phase)
        transitions.append(t)
        if on_transition is not None:
            on_transition(wp, t, obs)
        state = observed
        if t.unexpected and cfg.stop_on_unexpected:
            stopped = wp.index
            break
    return ExecutionResult(tuple(transitions), task.outcome(), total, stopped is None, stopped, tuple(per_wp))
