"""The hybrid controller of the paper's Algorithm 2, as hooks on the one rollout loop.

1. Plan on the approximate model. Before executing, the failure map is evaluated over the
   plan's states s_0 .. s_n (the state each transition starts from: the start, then every
   waypoint's expected state, each with its predicted contact and the transition's action)
   and the states between them along the planned path, every :data:`PATH_STEP_M`, with the
   perceived target as reference (see :func:`plan_states`). If any has a predicted failure probability
   (the GP mean) of at least tau, the planner replans to a sample of the skill's initiation
   set (:class:`~patchdata.episode.Redirect`), that plan is executed, and the skill acts.
2. If the failure map predicted nothing, the plan executes; an unexpected transition during
   execution (a failure the map did not predict) hands over the same way: replan from there
   to a sample of the initiation set, execute, then the skill (the paper's recovery).
3. Without any plan, the hybrid plans straight to a sample of the initiation set.

Every decision is logged on the episode's ``/decision`` topic: ``predicted_failure``
(first waypoint over tau, its probability and standard deviation, the largest
probability), ``initiation_sample`` (the sampled grip-site pose), ``replan`` or
``replan_failed``, and ``handover`` (to the skill, and why).

The learned parts come from a :class:`HybridModels` (``eval.learned`` loads one from a
``patchdata train all`` bundle).

Usage::

    hooks = HybridHooks(task, models, seed=5, trial=3)
    result = run_episode(rollout, 3, 5, task.spec.make_planner, guard=hooks.guard,
                         handover=hooks.handover, finisher=hooks.finisher)
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from patchdata.anomaly import Transition
from patchdata.control import Checkpoint, Command, Controller, Decision
from patchdata.geometry import Pose
from patchdata.planning.executor import ExecutorConfig, PlanExecutor
from patchdata.planning.plan import NoPlanError, Plan
from patchdata.episode import Redirect
from patchdata.rollout import Rollout
from patchdata.tasks.base import Observation, Task
from patchdata.vocabulary import DecisionKind, FinishReason, Phase

HYBRID_STREAM = 13
"""Random stream of the initiation-set samples: ``default_rng([seed, trial, HYBRID_STREAM])``."""

PATH_STEP_M = 0.002
"""Spacing of the states checked between a plan's waypoints: the executor's arrival
tolerance (``ExecutorConfig.tol_m``). The map is trained on *observed* start states, which lie
anywhere within that tolerance of a waypoint (or where the arm stalled), so checking the
waypoints' nominal states alone misses a failure region narrower than a waypoint spacing:
measured on the paper-sized bundle, the map gave 0.90 at the observed start of the failing
insert transition (3.0 cm above the slot) and 0.12 at the plan's nominal 2.8 and 3.3 cm
(docs/evaluation.md)."""


class PlanStates(NamedTuple):
    """States along a plan, each with the transition (waypoint index) it belongs to."""

    pos: np.ndarray
    quat: np.ndarray
    contact: np.ndarray
    action: np.ndarray
    transition: np.ndarray


class HybridModels(Protocol):
    """What the hybrid controller needs of its learned models."""

    threshold: float

    def plan_failure(self, plan: Plan, obs: Observation, target_key: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Predicted failure probability (GP mean), its standard deviation and the transition
        (waypoint index) of each state along the plan (:func:`plan_states`)."""

    def sample_goal(self, obs: Observation, target_key: str, rng: np.random.Generator) -> Pose:
        """A grip-site pose (world frame) sampled from the skill's initiation set."""

    def skill(self) -> Controller:
        """A new skill controller (the learned model-free policy)."""


def plan_states(plan: Plan, step_m: float | None = None) -> PlanStates:
    """The states s_0 .. s_n each plan transition starts from, with their predicted contact
    and the transition's action; with ``step_m``, also the states every ``step_m`` along each
    transition's straight path (orientation interpolated by slerp), which the executor passes
    through on its way to the waypoint."""
    starts = [plan.start] + [wp.expected for wp in plan.waypoints[:-1]]
    contacts = [False] + [wp.contact for wp in plan.waypoints[:-1]]
    rows: list[tuple[np.ndarray, np.ndarray, float, np.ndarray, int]] = []
    for i, (a, wp, contact) in enumerate(zip(starts, plan.waypoints, contacts)):
        b = wp.expected
        length = float(np.linalg.norm(b.position - a.position))
        n = 1 if step_m is None else max(1, int(np.ceil(length / step_m - 1e-9)))
        fractions = np.arange(n) / n
        pos = a.position + fractions[:, None] * (b.position - a.position)
        quat = Slerp([0.0, 1.0], Rotation.from_quat([a.quat, b.quat]))(fractions).as_quat() if n > 1 else np.array([a.quat])
        for k in range(n):
            rows.append((pos[k], quat[k], float(contact), np.asarray(wp.action, dtype=float), i))
    return PlanStates(
        np.array([r[0] for r in rows]),
        np.array([r[1] for r in rows]),
        np.array([r[2] for r in rows]),
        np.array([r[3] for r in rows]),
        np.array([r[4] for r in rows], dtype=int),
    )


class StagedController(Controller):
    """Runs controllers one after the other; a stage is built when the previous one ends."""

    def __init__(self, stages: list) -> None:
        self._factories = list(stages)
        self._current: Controller | None = None
        self._issuer: Controller | None = None
        """The stage whose command the loop executes next (None: the staged controller's own hold)."""
        self._task: Task | None = None
        self._pending: list[Decision] = []

    @property
    def cameras(self) -> tuple[str, ...]:  # type: ignore[override]
        return self._current.cameras if self._current is not None else ()

    @property
    def phase(self) -> str:  # type: ignore[override]
        return self._current.phase if self._current is not None else Phase.PLAN

    def _next(self, obs: Observation) -> bool:
        while self._factories:
            stage = self._factories.pop(0)(obs)
            if stage is None:
                continue
            self._current = stage
            stage.start(self._task, obs)
            return True
        self._current = None
        return False

    def start(self, task: Task, obs: Observation) -> None:
        """Build and start the first stage."""
        self._task = task
        self._next(obs)

    def act(self, obs: Observation, images: dict[str, np.ndarray]) -> Command | Checkpoint | None:
        """The current stage's next command; moves on to the next stage when one ends."""
        while self._current is not None:
            out = self._current.act(obs, images)
            self._pending.extend(self._current.decisions())
            if out is not None:
                self._issuer = self._current
                return out
            self._next(obs)
            if self._current is not None and set(self._current.cameras) - set(images):
                # the new stage reads cameras the loop did not render for this step: hold once
                self._issuer = None
                return Command(np.concatenate([np.zeros(3), obs.eef_quat, [1.0 if obs.gripper_width < 0.03 else -1.0]]), self._current.phase)
        return None

    def execute(self, action: np.ndarray, noise) -> np.ndarray:
        """The executed action as the stage that gave the command executes it (a stage may
        drive with another action than the one it logs as intended:
        :class:`eval.corrections.CorrectedSkill`)."""
        if self._issuer is not None:
            return self._issuer.execute(action, noise)
        return super().execute(action, noise)

    def decisions(self) -> list[Decision]:
        """Decisions of the stages since the last call."""
        out, self._pending = self._pending, []
        return out

    def add_decision(self, decision: Decision) -> None:
        """Queue a decision to be logged with the next step."""
        self._pending.append(decision)


class HybridHooks:
    """Algorithm 2 as ``guard`` / ``handover`` / ``finisher`` hooks (see the module docstring)."""

    def __init__(self, task: Task, models: HybridModels, seed: int, trial: int, attempts: int = 5, executor: ExecutorConfig | None = None) -> None:
        self.task = task
        self.models = models
        self.rng = np.random.default_rng([int(seed), int(trial), HYBRID_STREAM])
        self.attempts = attempts
        self.executor = executor or ExecutorConfig()
        self.rollout: Rollout | None = None
        self.record: dict = {"predicted_failure": None, "handover": None, "replans": 0, "replan_failed": 0}

    # -- planning to the initiation set --------------------------------------------------
    def _replan(self, obs: Observation, log) -> Plan | None:
        planner = self.rollout.planner if self.rollout is not None else None
        if planner is None:
            return None
        for attempt in range(self.attempts):
            goal = self.models.sample_goal(obs, self.task.target_key(), self.rng)
            log(Decision(DecisionKind.INITIATION_SAMPLE, {"attempt": attempt, "pose": goal.as_dict()}))
            try:
                plan = planner.plan(obs, goal=goal)
            except NoPlanError as exc:
                log(Decision(DecisionKind.REPLAN_FAILED, {"attempt": attempt, "reason": exc.reason}))
                self.record["replan_failed"] += 1
                continue
            self.record["replans"] += 1
            log(Decision(DecisionKind.REPLAN, {"attempt": attempt, "waypoints": len(plan.waypoints), "phases": plan.phases()}))
            return plan
        return None

    # -- the hooks -----------------------------------------------------------------------
    def guard(self, plan: Plan | None, obs: Observation, rollout: Rollout) -> Plan | Redirect | None:
        """Check the plan's states against the failure map; redirect if any is predicted to fail."""
        self.rollout = rollout
        if plan is None:
            return None
        mean, std, transition = self.models.plan_failure(plan, obs, self.task.target_key())
        over = np.flatnonzero(mean >= self.models.threshold)
        if over.size == 0:
            rollout.log_decision(Decision(DecisionKind.FAILURE_MAP, {"max_probability": float(mean.max()), "states": int(mean.size)}))
            return plan
        first = int(over[0])
        waypoint = plan.waypoints[int(transition[first])]
        details = {
            "state": first,
            "states": int(mean.size),
            "waypoint": waypoint.index,
            "phase": waypoint.phase,
            "probability": float(mean[first]),
            "std": float(std[first]),
            "max_probability": float(mean.max()),
        }
        self.record["predicted_failure"] = details
        rollout.log_decision(Decision(DecisionKind.PREDICTED_FAILURE, details))
        replan = self._replan(obs, rollout.log_decision)
        if replan is None:
            return plan
        return Redirect(replan, "predicted_failure")

    def handover(self, transition: Transition) -> bool:
        """An unexpected transition the map did not predict hands over (the paper's recovery)."""
        return transition.unexpected

    def finisher(self, reason: str) -> Controller | None:
        """The skill after a redirect; replan-then-skill after a hand-over or without a plan."""
        if reason == FinishReason.PLAN_DONE:
            return None
        self.record["handover"] = reason
        if reason == FinishReason.REDIRECTED:
            staged = StagedController([lambda obs: self.models.skill()])
            staged.add_decision(Decision(DecisionKind.HANDOVER, {"to": Phase.SKILL, "reason": "initiation set reached"}))
            return staged

        def replan_stage(obs: Observation) -> Controller | None:
            plan = self._replan(obs, staged.add_decision)
            return PlanExecutor(plan, self.executor, phase=Phase.REPLAN) if plan is not None else None

        staged = StagedController([replan_stage, lambda obs: self.models.skill()])
        staged.add_decision(Decision(DecisionKind.HANDOVER, {"to": Phase.SKILL, "reason": reason}))
        return staged

    def summary(self) -> dict:
        """What the hybrid decided, for the episode summary."""
        return dict(self.record)
