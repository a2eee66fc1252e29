"""The pure-planner baseline: plan on the approximate model, execute, label, judge.

It is :func:`patchdata.episode.run_episode` with no hand-over and no finisher. For every
selected trial: reset the task, plan from the observation (the planner sees only
perceived poses), run the whole plan on the true simulation waypoint by waypoint with the
anomaly detector labelling every transition, and judge the outcome on the true state. A trial
without a plan is recorded as a failure with reason ``no_plan`` (the planner's reason kept
beside it) and the run goes on; so is a trial whose execution raised an error.

Usage::

    from eval.planner_baseline import BaselineConfig, run_baseline, totals
    results = run_baseline(BaselineConfig(task="shape-insertion", obstacle=True, trials=(0, 3)))
    totals(results)     # {'success': 0, 'partial': 1, 'failure': 1, 'unexpected_transitions': 3, ...}
"""

from __future__ import annotations

import traceback
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

from patchdata.anomaly import AnomalyDetector, TransitionModel
from patchdata.planning.executor import ExecutorConfig
from patchdata.episode import EpisodeResult, run_episode
from patchdata.rollout import Rollout
from patchdata.config import DictConfig

OUTCOMES = ("success", "partial", "failure")


@dataclass(frozen=True)
class BaselineConfig(DictConfig):
    """One baseline run: task, obstacle, seed, trials and the detector's model."""

    task: str = "shape-insertion"
    obstacle: bool = False
    seed: int = 0
    trials: tuple[int, ...] | None = None
    """Trial indices; None means all of the task's trials."""
    transition_model: TransitionModel = field(default_factory=TransitionModel)
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)

    def to_dict(self) -> dict:
        """JSON-ready form (with the detector's implied bound)."""
        out = asdict(self)
        out["transition_model"] = self.transition_model.to_dict()
        out["trials"] = None if self.trials is None else list(self.trials)
        return out


@dataclass(frozen=True)
class TrialResult:
    """How one trial went."""

    trial: int
    description: str
    outcome: str
    reason: str
    unexpected_transitions: int
    transitions: int
    planning_time_s: float
    execution_time_s: float
    planned: bool
    planner_reason: str = ""
    """Why no plan was found (empty when there was one)."""
    message: str = ""
    first_unexpected: dict | None = None
    """Index, phase and reason of the first unexpected transition."""
    outcome_details: dict = field(default_factory=dict)
    plan_stats: dict = field(default_factory=dict)
    transition_log: tuple[dict, ...] = ()
    force: dict = field(default_factory=dict)
    """Median, 95th percentile and maximum external wrist force over the executed steps (N)."""

    def to_dict(self, with_transitions: bool = True) -> dict:
        """JSON-ready form."""
        out = asdict(self)
        out["planning_time_s"] = round(self.planning_time_s, 4)
        out["execution_time_s"] = round(self.execution_time_s, 3)
        out["transition_log"] = list(self.transition_log) if with_transitions else []
        return out


def trial_result(result: EpisodeResult) -> TrialResult:
    """The baseline's record of one episode of the rollout loop."""
    first = result.first_unexpected
    planned = result.plan is not None
    if not planned:
        no_plan = result.no_plan or {"reason": "", "message": ""}
        return TrialResult(
            result.trial,
            result.description,
            "failure",
            "no_plan",
            0,
            0,
            result.planning_time_s,
            0.0,
            False,
            no_plan["reason"],
            no_plan["message"],
            outcome_details=result.outcome.details,
            force=result.force_stats(),
        )
    plan = result.plan
    return TrialResult(
        result.trial,
        result.description,
        result.outcome.outcome,
        result.outcome.reason,
        result.n_unexpected,
        len(result.transitions),
        result.planning_time_s,
        result.execution_time_s,
        True,
        first_unexpected=None if first is None else {"index": first.index, "phase": first.phase, "reason": first.reason},
        outcome_details=result.outcome.details,
        plan_stats={**plan.stats, "waypoints": len(plan.waypoints), "grasp": plan.grasp},
        transition_log=tuple(t.to_dict() for t in result.transitions),
        force=result.force_stats(),
    )


def run_trial(task, trial: int, seed: int, detector: AnomalyDetector, executor: ExecutorConfig) -> TrialResult:
    """Reset ``task`` to ``trial``, plan, execute the whole plan and judge (no logging)."""
    rollout = Rollout(task, detector)
    try:
        result = run_episode(rollout, trial, seed, task.spec.make_planner, executor)
    except Exception as exc:  # a simulator error ends this trial only
        message = f"{type(exc).__name__}: {exc}"
        traceback.print_exc()
        return TrialResult(trial, task.describe_trial(trial), "failure", "execution_error", 0, 0, 0.0, 0.0, True, "", message)
    return trial_result(result)


def run_baseline(
    config: BaselineConfig, task=None, on_trial: Callable[[TrialResult], None] | None = None, trials: Sequence[int] | None = None
) -> list[TrialResult]:
    """Run the baseline over the configured trials (``trials`` overrides the config's).

    ``task`` may be passed to reuse a built task (it must match ``config.task`` and
    ``config.obstacle``); ``on_trial`` is called after every trial (a progress bar, say).
    """
    from patchdata.tasks import make_task, spec

    task_spec = spec(config.task)
    own = task is None
    if own:
        task = make_task(task_spec.id, obstacle=config.obstacle)
    indices = list(trials if trials is not None else (config.trials if config.trials is not None else range(task_spec.n_trials)))
    detector = AnomalyDetector(config.transition_model)
    results = []
    try:
        for index in indices:
            result = run_trial(task, index, config.seed, detector, config.executor)
            results.append(result)
            if on_trial is not None:
                on_trial(result)
    finally:
        if own:
            task.close()
    return results


def totals(results: Sequence[TrialResult]) -> dict:
    """Outcome counts, unexpected transitions and planning times over ``results``."""
    counts = {k: sum(r.outcome == k for r in results) for k in OUTCOMES}
    planned = [r for r in results if r.planned]
    times = sorted(r.planning_time_s for r in planned)
    return {
        **counts,
        "trials": len(results),
        "no_plan": sum(not r.planned for r in results),
        "hit_obstacle": sum(r.reason == "hit_obstacle" for r in results),
        "unexpected_transitions": sum(r.unexpected_transitions for r in results),
        "trials_with_unexpected": sum(r.unexpected_transitions > 0 for r in results),
        "median_planning_time_s": round(times[len(times) // 2], 4) if times else None,
    }


def payload(config: BaselineConfig, results: Sequence[TrialResult], with_transitions: bool = True) -> dict:
    """The JSON document ``patchdata plan --out`` writes."""
    return {
        "config": config.to_dict(),
        "trials": [r.to_dict(with_transitions) for r in results],
        "totals": totals(results),
    }
