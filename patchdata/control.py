"""The controller protocol: anything that acts in a task episode.

The planner's plan executor, the scripted and teleoperated experts, the learned skill, the
DMP and the imitation policies are all :class:`Controller` objects, and one rollout loop
(:mod:`patchdata.rollout`) runs them: it asks the controller for the next action, steps the
task, observes, logs the frame, labels plan transitions and judges the outcome. A controller
never steps the task itself.

Each call of :meth:`Controller.act` returns one of

* a :class:`Command` -- the next intended action (``[dx, dy, dz, qx, qy, qz, qw, gripper]``,
  see :mod:`patchdata.tasks.base`) and the phase it belongs to;
* a :class:`Checkpoint` -- a plan transition has just ended (the waypoint was reached, or
  the motion stalled): the loop observes and labels the transition from the previous
  checkpoint's state against the waypoint's expected state, and may hand over;
* ``None`` -- the controller is done.

Controllers that read images name their cameras in :attr:`Controller.cameras`; the loop
renders those (and only those) before each :meth:`act`, so a planner or a DMP costs no
rendering. Controllers that may read the true state (the scripted experts) get the task in
:meth:`Controller.start`; learned controllers must only use the observation and images.

Usage::

    class Hold(Controller):
        phase = Phase.POLICY
        def act(self, obs, images):
            return Command(np.concatenate([np.zeros(3), obs.eef_quat, [1.0]]), self.phase)

    result = rollout.run(Hold(), max_steps=20)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from patchdata.vocabulary import Phase

if TYPE_CHECKING:
    from patchdata.experts.dart import DartNoise
    from patchdata.planning.plan import Waypoint
    from patchdata.tasks.base import Observation, Task


@dataclass(frozen=True)
class Command:
    """One intended action and the phase (and plan waypoint) it belongs to."""

    action: np.ndarray
    phase: str
    waypoint: int = -1
    """Index of the plan waypoint the action drives to (-1 outside a plan)."""


@dataclass(frozen=True)
class Checkpoint:
    """A plan transition ended: label it against ``waypoint``'s expected state."""

    waypoint: "Waypoint"


@dataclass(frozen=True)
class Decision:
    """A decision a controller took, logged on the episode's ``/decision`` topic.

    ``kind`` is e.g. ``predicted_failure``, ``initiation_sample`` or ``handover``.
    """

    kind: str
    details: dict[str, Any] = field(default_factory=dict)


class Controller:
    """Base class of everything that acts in an episode (see the module docstring)."""

    phase: str = Phase.PLAN
    """Phase of the frames this controller produces (one of
    :data:`patchdata.dataset.schema.PHASES`); a controller may also set it per command."""
    cameras: tuple[str, ...] = ()
    """Cameras :meth:`act` reads; the loop renders only these."""
    noisy: bool = False
    """Whether the loop adds DART noise to the executed actions (demonstrations)."""

    def start(self, task: "Task", obs: "Observation") -> None:
        """Called once when the controller takes over, with the current observation."""

    def act(self, obs: "Observation", images: dict[str, np.ndarray]) -> Command | Checkpoint | None:
        """The next command, a checkpoint, or None when done."""
        raise NotImplementedError

    def decisions(self) -> list[Decision]:
        """Decisions taken since the last call (the loop logs and clears them)."""
        return []

    def summary(self) -> dict[str, Any]:
        """What this controller wants recorded in the episode summary."""
        return {}

    def execute(self, action: np.ndarray, noise: "DartNoise | None") -> np.ndarray:
        """The action the loop executes for the intended ``action``: with the episode's DART
        noise when :attr:`noisy`. A controller may bound it (the teleoperated expert scales
        the noise to the operator's step and limits how far the hand presses down)."""
        if self.noisy and noise is not None:
            return noise.apply(action)
        return np.asarray(action, dtype=float)


class GeneratorController(Controller):
    """A controller from a generator of ``(intended action, segment)`` pairs.

    The scripted and teleoperated experts are written as generators that read the task's
    state between steps; ``phase_prefix + segment`` is the phase of each command.
    """

    noisy = True

    def __init__(self, make_actions, phase_prefix: str = "expert_") -> None:
        self._make_actions = make_actions
        self._prefix = phase_prefix
        self._actions = None

    def start(self, task: "Task", obs: "Observation") -> None:
        """Create the generator."""
        self._actions = iter(self._make_actions())

    def act(self, obs: "Observation", images: dict[str, np.ndarray]) -> Command | None:
        """The generator's next action, or None once it is exhausted."""
        if self._actions is None:
            raise RuntimeError("start() must be called before act()")
        item = next(self._actions, None)
        if item is None:
            return None
        action, segment = item
        return Command(np.asarray(action, dtype=float), f"{self._prefix}{segment}")
