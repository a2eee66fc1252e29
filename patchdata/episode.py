"""The episode skeleton every caller runs on the rollout loop (:class:`patchdata.rollout.Rollout`).

:func:`run_episode` is the episode skeleton of every caller -- the recorder's Algorithm 1,
the pure-planner baseline, the DMP baseline and the hybrid controller of Algorithm 2 are
this one function with different hooks (:func:`execute_plan` runs one plan alone, without it):

1. reset the task to ``(trial, seed)`` and plan on the approximate model (``planner``; a
   planner that raises :class:`~patchdata.planning.plan.NoPlanError` leaves no plan);
2. ``guard(plan, obs, rollout)`` sees the plan (its expected states) before execution and
   returns the plan to execute -- the same one or a truncated one -- or a :class:`Redirect`
   holding a new plan to another goal (Algorithm 2's replan to the skill's initiation set,
   whose frames get the phase ``redirect_phase``), or None to execute nothing;
3. the plan executes; after every labelled transition ``handover(transition)`` may stop it
   (Algorithm 1 at the first unexpected transition, Algorithm 2's recovery);
4. ``finisher(reason)`` may return a controller to finish the task; the reason is a
   :class:`~patchdata.vocabulary.FinishReason`: ``"handover"`` (the plan was stopped),
   ``"no_plan"``, ``"plan_done"`` (the planner's plan ran to its end), ``"redirected"`` (the
   guard's other plan ran to its end) or ``"no_planner"``;
5. the outcome is judged on the true state.

Usage::

    rollout = Rollout(task, AnomalyDetector(), writer=None)
    result = run_episode(rollout, trial=3, seed=5, make_planner=task.spec.make_planner,
                         handover=lambda t: t.unexpected,
                         finisher=lambda reason: expert if reason == FinishReason.HANDOVER else None)
    result.outcome.outcome, result.n_unexpected, result.frames
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from patchdata.anomaly import AnomalyDetector, Transition
from patchdata.control import Controller, Decision
from patchdata.rollout import HandoverHook, Planner, Rollout
from patchdata.vocabulary import DecisionKind, FinishReason, Phase

if TYPE_CHECKING:
    from patchdata.planning.executor import ExecutorConfig
    from patchdata.planning.plan import Plan
    from patchdata.tasks.base import Observation, Task
    from patchdata.tasks.outcome import Outcome

GuardHook = Callable[["Plan | None", "Observation", "Rollout"], "Plan | Redirect | None"]
FinisherHook = Callable[[str], "Controller | None"]


@dataclass(frozen=True)
class Redirect:
    """A guard's answer that replaces the plan by one to another goal."""

    plan: "Plan"
    reason: str = ""


class _UnexpectedCounts:
    """The unexpected transitions of a result's ``transitions`` field (an episode's or a plan's)."""

    @property
    def n_unexpected(self) -> int:
        """Number of unexpected transitions."""
        return sum(t.unexpected for t in self.transitions)

    @property
    def first_unexpected(self) -> Transition | None:
        """The first unexpected transition, if any."""
        return next((t for t in self.transitions if t.unexpected), None)


@dataclass
class EpisodeResult(_UnexpectedCounts):
    """How one episode went (see :func:`run_episode`)."""

    trial: int
    seed: int
    description: str
    outcome: "Outcome"
    plan: "Plan | None" = None
    """The plan the planner made for the task's own goal (None without one)."""
    executed_plan: "Plan | None" = None
    """The plan that was executed (the guard may have changed it)."""
    no_plan: dict | None = None
    """``{"reason", "message"}`` when the planner found no plan."""
    transitions: list[Transition] = field(default_factory=list)
    handover: Transition | None = None
    finisher: str | None = None
    """Why a finishing controller ran (``handover``, ``no_plan``, ``plan_done``, ``no_planner``), or None."""
    finisher_steps: int = 0
    """Steps of the finishing controller that the episode keeps (0 for a discarded take)."""
    review: str | None = None
    """How a reviewed finisher's demonstration ended: ``accepted`` or ``discarded``."""
    redos: int = 0
    """Takes of a reviewed finisher that were redone."""
    frames: int = 0
    planning_time_s: float = 0.0
    execution_time_s: float = 0.0
    forces: list[float] = field(default_factory=list)
    controller_summary: dict = field(default_factory=dict)
    error: str | None = None

    def force_stats(self) -> dict:
        """Median, 95th percentile and maximum of the external wrist force (N) over the steps."""
        if not self.forces:
            return {"median_n": None, "p95_n": None, "max_n": None}
        f = np.asarray(self.forces)
        return {"median_n": round(float(np.median(f)), 3), "p95_n": round(float(np.percentile(f, 95)), 3), "max_n": round(float(f.max()), 3)}


@dataclass(frozen=True)
class ExecutionResult(_UnexpectedCounts):
    """What running one plan with :func:`execute_plan` did."""

    transitions: tuple[Transition, ...]
    outcome: "Outcome"
    steps: int
    completed: bool
    stopped_at: int | None = None


def execute_plan(
    task: "Task",
    plan: "Plan",
    detector: AnomalyDetector | None = None,
    config: "ExecutorConfig | None" = None,
) -> ExecutionResult:
    """Execute ``plan`` on ``task`` from its current state and label every transition.

    The plan runs as a :class:`~patchdata.planning.executor.PlanExecutor` on the rollout loop
    without logging and without an episode around it (no reset, no planner, no finisher);
    with ``config.stop_on_unexpected`` it stops at the first unexpected transition.
    """
    from patchdata.planning.executor import ExecutorConfig, PlanExecutor

    cfg = config or ExecutorConfig()
    rollout = Rollout(task, detector)
    rollout.resume()
    segment = rollout.run(PlanExecutor(plan, cfg), handover=(lambda t: t.unexpected) if cfg.stop_on_unexpected else None)
    stopped = segment.handover.index if segment.handover is not None else None
    return ExecutionResult(tuple(segment.transitions), task.outcome(), segment.steps, stopped is None, stopped)


PLANNER_STREAM = 11
"""Random stream of an episode's planner: ``make_planner(seed=(seed, trial, PLANNER_STREAM))``."""


def planner_seed(seed: int, trial: int) -> tuple[int, int, int]:
    """The planner seed of an episode: every caller plans ``(trial, seed)`` identically."""
    return (int(seed), int(trial), PLANNER_STREAM)


def run_episode(
    rollout: Rollout,
    trial: int,
    seed: int,
    make_planner: Callable[[Any], Planner] | None,
    executor_config=None,
    guard: GuardHook | None = None,
    handover: HandoverHook | None = None,
    finisher: FinisherHook | None = None,
    plan_phase: str = Phase.PLAN,
    redirect_phase: str = Phase.REPLAN,
    finisher_max_steps: int | None = None,
) -> EpisodeResult:
    """Reset, plan, guard, execute with hand-over, finish and judge (module docstring).

    ``make_planner(seed)`` builds the planner (e.g. ``task.spec.make_planner``); it gets
    :func:`planner_seed` of the episode, so the same ``(trial, seed)`` gives the same plan
    in every caller. None means no planner: the finisher acts from the start.
    """
    from patchdata.planning.executor import PlanExecutor
    from patchdata.planning.plan import NoPlanError

    task = rollout.task
    obs = rollout.reset(trial, seed)
    result = EpisodeResult(trial, seed, task.describe_trial(trial), task.outcome())
    t0 = time.perf_counter()
    plan = None
    planner = make_planner(planner_seed(seed, trial)) if make_planner is not None else None
    rollout.planner = planner
    if planner is not None:
        try:
            plan = planner.plan(obs)
        except NoPlanError as exc:
            result.no_plan = {"reason": exc.reason, "message": str(exc)}
            rollout.log_decision(Decision(DecisionKind.NO_PLAN, {"reason": exc.reason, "message": str(exc)}))
    result.plan = plan
    guarded = guard(plan, obs, rollout) if guard is not None else plan
    redirected = isinstance(guarded, Redirect)
    executed = guarded.plan if redirected else guarded
    result.executed_plan = executed
    result.planning_time_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    reason = FinishReason.NO_PLANNER if planner is None else (FinishReason.NO_PLAN if plan is None else None)
    if executed is not None:
        rollout.log_plan(executed)
        segment = rollout.run(PlanExecutor(executed, executor_config, phase=redirect_phase if redirected else plan_phase), handover=handover)
        result.handover = segment.handover
        reason = FinishReason.HANDOVER if segment.handover is not None else (FinishReason.REDIRECTED if redirected else FinishReason.PLAN_DONE)
    elif plan is not None:
        reason = FinishReason.PLAN_DONE
    controller = finisher(reason) if finisher is not None and reason is not None else None
    if controller is not None:
        result.finisher = reason
        segment = rollout.run(controller, max_steps=finisher_max_steps)
        result.finisher_steps = segment.steps
        result.review = segment.review
        result.redos = segment.redos
        result.controller_summary = controller.summary()
    result.execution_time_s = time.perf_counter() - t1
    result.transitions = list(rollout.transitions)
    result.frames = rollout.frames
    result.forces = list(rollout.forces)
    result.outcome = task.outcome()
    return result
