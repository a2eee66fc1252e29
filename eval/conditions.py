"""The evaluated conditions and the rollout-loop hooks each one runs with.

=====================  ==========================================================================
``planner``            the pure planner: plan on the approximate model, execute all of it
``hybrid``             Algorithm 2 (:mod:`eval.hybrid`) with a ``train all`` bundle
``hybrid-N``           the same with the models trained on the first N demonstrations
``dmp``                the planner grasps and lifts (the task's ``pick_phases``), the DMP
                       transports and inserts (paper V-A)
``imitation``          a whole-task imitation policy from the start (the bundle's ``imitation``
                       part: VAE z + end-effector pose -> random forest, or a lerobot policy)
``hybrid-paper``       Algorithm 2 with the paper's skill formulation (VAE z of 5 + end-effector
                       pose -> random forest: the bundle's ``skill_paper`` part)
``expert-observed``    diagnostic: Algorithm 2 with the observation-only demonstrator in the
                       skill's place (what a perfect copy of the demonstrations can do)
``expert-true``        diagnostic: the scripted expert on the *true* state in the skill's place
                       (the pipeline's ceiling; not deployable: it reads the simulator)
=====================  ==========================================================================

Diagnostic conditions are marked ``deployable: false`` (``expert-true``) or ``learned: false``
in every results file.

Usage::

    condition = parse_condition("hybrid-5")
    hooks = episode_hooks(condition, task, models, seed=1_000_000, trial=3)
    result = run_episode(rollout, 3, 1_000_000, **hooks.run_kwargs())
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from patchdata.control import Controller
from patchdata.planning.plan import Plan
from patchdata.rollout import Rollout
from patchdata.tasks.base import Observation, Task
from patchdata.vocabulary import FinishReason

KINDS = ("planner", "hybrid", "dmp", "imitation")
NEEDS_MODELS = {"hybrid", "dmp", "imitation"}
_NAME = re.compile(r"^(?P<kind>planner|hybrid|dmp|imitation)(?:-(?P<demos>\d+))?$")
VARIANTS = {"hybrid-paper": "paper", "expert-observed": "expert-observed", "expert-true": "expert-true"}
"""Hybrid conditions whose skill is not the bundle's default one (the module docstring)."""


class ConditionError(ValueError):
    """A condition name or its models cannot be used; the message says why and the fix."""


@dataclass(frozen=True)
class Condition:
    """One evaluated controller: its kind and, for the hybrid sweep, the number of demos."""

    name: str
    kind: str
    demos: int | None = None
    variant: str | None = None
    """For the hybrid: ``paper`` (the paper's skill formulation), ``expert-observed`` or
    ``expert-true`` (a scripted expert in the skill's place), None (the default skill)."""

    @property
    def needs_models(self) -> bool:
        """Whether the condition runs trained models."""
        return self.kind in NEEDS_MODELS

    @property
    def learned(self) -> bool:
        """False where a scripted expert acts in the skill's place."""
        return self.variant not in ("expert-observed", "expert-true")

    @property
    def deployable(self) -> bool:
        """False where a controller reads the simulator's true state."""
        return self.variant != "expert-true"


def parse_condition(name: str) -> Condition:
    """``planner``, ``hybrid``, ``hybrid-N``, ``hybrid-paper``, ``expert-observed``, ``expert-true``,
    ``dmp`` or ``imitation``."""
    if name.strip() in VARIANTS:
        return Condition(name.strip(), "hybrid", None, VARIANTS[name.strip()])
    match = _NAME.match(name.strip())
    if match is None or (match.group("demos") and match.group("kind") != "hybrid"):
        raise ConditionError(f"unknown condition {name!r}; use planner, hybrid, hybrid-N (N demonstrations), hybrid-paper, expert-observed, expert-true, dmp or imitation")
    demos = int(match.group("demos")) if match.group("demos") else None
    return Condition(name.strip(), match.group("kind"), demos)


@dataclass
class EpisodeHooks:
    """Everything :func:`patchdata.rollout.run_episode` needs for one condition and episode."""

    make_planner: Callable[[Any], Any] | None
    guard: Callable | None = None
    handover: Callable | None = None
    finisher: Callable[[str], Controller | None] | None = None
    finisher_max_steps: int | None = None
    summary: Callable[[], dict] = field(default=lambda: {})

    def run_kwargs(self) -> dict:
        """Keyword arguments of ``run_episode``."""
        return {"make_planner": self.make_planner, "guard": self.guard, "handover": self.handover,
                "finisher": self.finisher, "finisher_max_steps": self.finisher_max_steps}


def keep_pick(task: Task) -> Callable[[Plan | None, Observation, Rollout], Plan | None]:
    """A guard that keeps only the grasp of the plan (the task's ``pick_phases``)."""
    keep = set(task.spec.pick_phases)

    def guard(plan: Plan | None, obs: Observation, rollout: Rollout) -> Plan | None:
        if plan is None:
            return None
        return dataclasses.replace(plan, waypoints=tuple(wp for wp in plan.waypoints if wp.phase in keep))

    return guard


def episode_hooks(condition: Condition, task: Task, models, seed: int, trial: int, max_steps: int = 800) -> EpisodeHooks:
    """The hooks of ``condition`` for one episode; ``models`` as loaded by :mod:`eval.learned`."""
    if condition.kind == "planner":
        return EpisodeHooks(task.spec.make_planner)
    if condition.kind == "hybrid":
        from eval.hybrid import HybridHooks

        hooks = HybridHooks(task, models, seed=seed, trial=trial)
        return EpisodeHooks(task.spec.make_planner, hooks.guard, hooks.handover, hooks.finisher, max_steps, hooks.summary)
    if condition.kind == "dmp":
        pick = keep_pick(task)
        grasp: dict = {}

        def guard(plan, obs, rollout):
            if plan is not None:
                grasp.update(plan.grasp)
            return pick(plan, obs, rollout)

        def finisher(reason: str):
            return models.dmp(place_yaw=grasp.get("place_yaw_rad")) if reason == FinishReason.PLAN_DONE else None

        return EpisodeHooks(task.spec.make_planner, guard, None, finisher, max_steps)
    if condition.kind == "imitation":
        return EpisodeHooks(None, finisher=lambda reason: models.policy(), finisher_max_steps=max_steps)
    raise ConditionError(f"unknown condition kind {condition.kind!r}")
