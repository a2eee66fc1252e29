"""What the planner returns: a list of waypoints with actions, expected states and contact.

A :class:`Plan` is the paper's s_0, s_1, ..., s_{n+1} with the n actions between them. Each
:class:`Waypoint` carries

* ``q`` -- the joint configuration of the expected state in the approximate model (and
  ``q_target`` that of the commanded pose, where the two differ),
* ``target`` -- the commanded grip-site pose, and ``gripper`` (-1 open, +1 closed),
* ``action`` -- the transition in the task's action space ``[dx, dy, dz, qx, qy, qz, qw,
  gripper]`` (translation from the previous waypoint's target, world frame),
* ``expected`` and ``contact`` -- the state the model predicts after the transition: the
  grip-site pose and whether the hand (or what it holds) is in contact. They differ from the
  target only where the model predicts contact: a commanded pose that would penetrate an
  object (pressing a piece onto the slot floor) is expected to stop where the bodies touch.

When no plan exists the planner raises :class:`NoPlanError` with a machine-readable reason.

Usage::

    plan = planner.plan(obs)
    for wp in plan.waypoints:
        print(wp.index, wp.phase, wp.target.pos, wp.contact)
    json.dumps(plan.to_dict())
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from patchdata.geometry import Pose


class NoPlanError(Exception):
    """The planner found no collision-free plan; ``reason`` is a short identifier."""

    def __init__(self, reason: str, message: str, details: dict | None = None) -> None:
        super().__init__(message)
        self.reason = reason
        self.details = details or {}


@dataclass(frozen=True)
class Waypoint:
    """One planned transition s_t -> s_{t+1} (see the module docstring)."""

    index: int
    phase: str
    q: np.ndarray
    target: Pose
    gripper: float
    action: np.ndarray
    expected: Pose
    contact: bool
    step_m: float = 0.015
    """Largest end-effector translation per control step the executor should use."""
    q_target: np.ndarray | None = None

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return {
            "index": self.index,
            "phase": self.phase,
            "q": [round(float(v), 6) for v in self.q],
            "target": self.target.as_dict(),
            "gripper": float(self.gripper),
            "action": [round(float(v), 6) for v in self.action],
            "expected": self.expected.as_dict(),
            "contact": bool(self.contact),
            "step_m": float(self.step_m),
            **({"q_target": [round(float(v), 6) for v in self.q_target]} if self.q_target is not None else {}),
        }


@dataclass(frozen=True)
class Plan:
    """A complete plan from the start state to the goal."""

    task: str
    q_start: np.ndarray
    start: Pose
    waypoints: tuple[Waypoint, ...]
    planning_time_s: float
    grasp: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)

    def phases(self) -> list[str]:
        """The phase names in order, without repeats."""
        out: list[str] = []
        for wp in self.waypoints:
            if not out or out[-1] != wp.phase:
                out.append(wp.phase)
        return out

    def keeping(self, phases) -> "Plan":
        """The plan with only the waypoints of ``phases`` (e.g. the task's ``pick_phases``:
        the grasp that a full-demo recording and the DMP condition keep)."""
        keep = set(phases)
        return replace(self, waypoints=tuple(wp for wp in self.waypoints if wp.phase in keep))

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return {
            "task": self.task,
            "q_start": [round(float(v), 6) for v in self.q_start],
            "start": self.start.as_dict(),
            "planning_time_s": round(self.planning_time_s, 4),
            "grasp": self.grasp,
            "stats": self.stats,
            "waypoints": [wp.to_dict() for wp in self.waypoints],
        }


class PlanBuilder:
    """Accumulates waypoints, computing each action from the previous target."""

    def __init__(self, start: Pose) -> None:
        self._last_target = start
        self.waypoints: list[Waypoint] = []

    def add(
        self,
        phase: str,
        q: np.ndarray,
        target: Pose,
        gripper: float,
        expected: Pose | None = None,
        contact: bool = False,
        step_m: float = 0.015,
        q_target: np.ndarray | None = None,
    ) -> Waypoint:
        """Append a waypoint; ``expected`` defaults to the target."""
        delta = target.position - self._last_target.position
        action = np.concatenate([delta, target.quat, [gripper]])
        qt = None if q_target is None else np.array(q_target, dtype=float)
        wp = Waypoint(len(self.waypoints), phase, np.array(q, dtype=float), target, float(gripper), action, expected or target, bool(contact), step_m, qt)
        self.waypoints.append(wp)
        self._last_target = target
        return wp
