"""The evaluated conditions: one class each (its models, its hooks), and the registry of them.

=====================  ==========================================================================
``planner``            the pure planner: plan on the approximate model, execute all of it
``hybrid``             Algorithm 2 (:mod:`eval.hybrid`) with a ``train all`` bundle
``hybrid-N``           the same with the models trained on the first N demonstrations
``hybrid-paper``       Algorithm 2 with the paper's skill formulation (VAE z of 5 + end-effector
                       pose -> random forest: the bundle's ``skill_paper`` part)
``expert-observed``    diagnostic: Algorithm 2 with the observation-only demonstrator in the
                       skill's place (what a perfect copy of the demonstrations can do)
``expert-true``        diagnostic: the scripted expert on the *true* state in the skill's place
                       (the pipeline's ceiling; not deployable: it reads the simulator)
``dmp``                the planner grasps and lifts (the task's ``pick_phases``), the DMP
                       transports and inserts (paper V-A)
``imitation``          a whole-task imitation policy from the start (the bundle's ``imitation``
                       part: VAE z + end-effector pose -> random forest, or a lerobot policy)
=====================  ==========================================================================

:data:`CONDITIONS` maps each name to its class (``patchdata eval --help`` lists it); a class
says which bundle parts it needs (:meth:`Condition.check_models`), loads them
(:meth:`Condition.load_models`, the controllers of :mod:`eval.learned`) and gives the
rollout-loop hooks of one episode (:meth:`Condition.episode_hooks`). A new condition is a
subclass with its own ``name`` added to :data:`CONDITIONS`.

Diagnostic conditions are marked ``deployable: false`` (``expert-true``) or ``learned: false``
in every results file. This module imports nothing heavy at the top: the command line lists
the registry before any simulator or model library loads.

Usage::

    condition = parse_condition("hybrid-5")
    condition.check_models(Path("models/demo"), "shape-insertion-v0")
    models = condition.load_models(Path("models/demo"), "shape-insertion-v0")
    hooks = condition.episode_hooks(task, models, seed=1_000_000, trial=3)
    result = run_episode(rollout, 3, 1_000_000, **hooks.run_kwargs())
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from patchdata.vocabulary import FinishReason

if TYPE_CHECKING:
    from patchdata.control import Controller
    from patchdata.tasks.base import Task

MAX_STEPS = 800
"""Step budget of a condition's finishing controller (replan then skill, DMP, policy): the
evaluation's default (:attr:`eval.evaluator.EvalConfig.max_steps`, ``--max-steps``) and the
corrections recorder's."""
HYBRID_PARTS = ("failure_map", "skill", "initiation")
"""The parts every hybrid needs (a skill that reads images also needs its VAE)."""
_SWEEP = re.compile(r"^(?P<base>[a-z][a-z-]*?)-(?P<demos>\d+)$")


class ConditionError(ValueError):
    """A condition name or its models cannot be used; the message says why and the fix."""


@dataclass
class EpisodeHooks:
    """Everything :func:`patchdata.episode.run_episode` needs for one condition and episode."""

    make_planner: Callable[[Any], Any] | None
    guard: Callable | None = None
    handover: Callable | None = None
    finisher: Callable[[str], Controller | None] | None = None
    finisher_max_steps: int | None = None
    summary: Callable[[], dict] = field(default=lambda: {})

    def run_kwargs(self) -> dict:
        """Keyword arguments of ``run_episode``."""
        return {
            "make_planner": self.make_planner,
            "guard": self.guard,
            "handover": self.handover,
            "finisher": self.finisher,
            "finisher_max_steps": self.finisher_max_steps,
        }


def _read(path: Path) -> dict:
    from patchdata.models.bundle import BundleError, read_config

    try:
        return read_config(path)
    except BundleError as exc:
        raise ConditionError(str(exc)) from None


@dataclass(frozen=True)
class Condition:
    """One evaluated controller. ``name`` is as written (``hybrid-5``); the class attributes
    say what kind of controller it is, as every results file records it."""

    name: str
    demos: int | None = None
    """For the hybrid sweep (``hybrid-N``): the models trained on the first N demonstrations."""

    key: ClassVar[str]
    """The registry name (:data:`CONDITIONS`)."""
    summary: ClassVar[str]
    """One line for ``patchdata eval --help``."""
    kind: ClassVar[str]
    """``planner``, ``hybrid``, ``dmp`` or ``imitation`` (stored in every results file)."""
    variant: ClassVar[str | None] = None
    """For the hybrid: ``paper`` (the paper's skill formulation), ``expert-observed`` or
    ``expert-true`` (a scripted expert in the skill's place), None (the default skill)."""
    needs_models: ClassVar[bool] = True
    """Whether the condition runs trained models."""
    learned: ClassVar[bool] = True
    """False where a scripted expert acts in the skill's place."""
    deployable: ClassVar[bool] = True
    """False where a controller reads the simulator's true state."""
    sweep: ClassVar[bool] = False
    """Whether ``<key>-N`` (models trained on N demonstrations) is a condition too."""
    parts: ClassVar[tuple[str, ...]] = ()
    """The bundle parts the condition reads."""
    missing_hint: ClassVar[str] = ""
    """Appended to the refusal when a part is missing: how to train it (:meth:`hint`)."""

    # -- the bundle -----------------------------------------------------------------------
    def bundle_path(self, root: Path, extra: list[Path] | None = None) -> Path:
        """The bundle directory the condition loads its models from."""
        return Path(root)

    def needed_parts(self, path: Path, parts: set[str]) -> tuple[str, ...]:
        """The parts of the bundle at ``path`` (holding ``parts``) the condition reads."""
        return self.parts

    def hint(self, missing: list[str]) -> str:
        """What the refusal for the ``missing`` parts adds: how to train them."""
        return self.missing_hint

    def check_render_size(self, path: Path, camera_size: int) -> None:
        """Raise ConditionError unless the condition's models read images of ``camera_size``."""

    def check_models(self, root: Path, task: str, extra: list[Path] | None = None, camera_size: int | None = None) -> None:
        """Raise ConditionError (one line) unless the bundle holds what the condition runs (and,
        with ``camera_size``, unless its models read images of that size)."""
        path = self.bundle_path(root, extra)
        doc = _read(path)
        if doc["model_type"] != "hybrid":
            raise ConditionError(f"{path} is a {doc['model_type']} bundle; condition {self.name} needs a bundle written by `patchdata train all`")
        parts = set(doc.get("parts", []))
        missing = [p for p in self.needed_parts(path, parts) if p not in parts]
        if missing:
            raise ConditionError(f"{path} has no {', '.join(missing)} part, which condition {self.name} needs{self.hint(missing)}")
        trained_on = {s.get("task") for s in doc.get("sessions", []) if s.get("task")}
        if trained_on and task not in trained_on:
            raise ConditionError(f"{path} was trained on {', '.join(sorted(trained_on))} sessions, not {task}; evaluate it on that task or train on {task}")
        if camera_size is not None:
            self.check_render_size(path, camera_size)

    def load_models(self, root: Path | None, task: str, extra: list[Path] | None = None):
        """The models object the condition's hooks use, from the checked bundle."""
        if root is None:
            raise ConditionError(f"condition {self.name} needs trained models: pass --models DIR")
        self.check_models(root, task, extra)
        return self._load(self.bundle_path(root, extra))

    def _load(self, path: Path):
        raise NotImplementedError

    # -- one episode ----------------------------------------------------------------------
    def episode_hooks(self, task: Task, models, seed: int, trial: int, max_steps: int = MAX_STEPS) -> EpisodeHooks:
        """The hooks of one episode; ``models`` as :meth:`load_models` gave them."""
        raise NotImplementedError


@dataclass(frozen=True)
class Planner(Condition):
    """Plan on the approximate model and execute all of it."""

    key = "planner"
    summary = "the pure planner: plan on the approximate model, execute all of it"
    kind = "planner"
    needs_models = False

    def check_models(self, root: Path, task: str, extra: list[Path] | None = None, camera_size: int | None = None) -> None:
        """The planner reads no models."""

    def load_models(self, root: Path | None, task: str, extra: list[Path] | None = None):
        """None: the planner reads no models."""
        return None

    def episode_hooks(self, task: Task, models, seed: int, trial: int, max_steps: int = MAX_STEPS) -> EpisodeHooks:
        """Only the task's planner."""
        return EpisodeHooks(task.spec.make_planner)


@dataclass(frozen=True)
class Hybrid(Condition):
    """Algorithm 2 with the bundle's failure map, initiation set and skill."""

    key = "hybrid"
    summary = "Algorithm 2 (eval.hybrid) with a `train all` bundle"
    kind = "hybrid"
    sweep = True
    parts = HYBRID_PARTS
    skill_part: ClassVar[str] = "skill"
    """The bundle part that holds the skill."""
    expert: ClassVar[str | None] = None
    """``observed`` or ``true``: a scripted expert acts in the skill's place."""

    def bundle_path(self, root: Path, extra: list[Path] | None = None) -> Path:
        """``root``, or for ``hybrid-N`` the first of ``root/sweep/demos-N`` and
        ``EXTRA/demos-N`` that exists."""
        if self.demos is None:
            return Path(root)
        for candidate in [Path(root) / "sweep" / f"demos-{self.demos}", *[Path(d) / f"demos-{self.demos}" for d in extra or []]]:
            if candidate.exists():
                return candidate
        return Path(root) / "sweep" / f"demos-{self.demos}"

    def needed_parts(self, path: Path, parts: set[str]) -> tuple[str, ...]:
        """The hybrid's parts, and the skill's VAE where the skill reads images."""
        needed = self.parts
        if "skill" in parts and "skill" in needed:
            from patchdata.models.specs import SkillSpec

            if SkillSpec.from_bundle_config(_read(path / "skill")["config"]).reads_image and not (path / "skill" / "vae").exists():
                needed = needed + ("vae",)
        return needed

    def check_models(self, root: Path, task: str, extra: list[Path] | None = None, camera_size: int | None = None) -> None:
        """As :meth:`Condition.check_models`; ``hybrid-N`` first needs its sweep bundle."""
        path = self.bundle_path(root, extra)
        if self.demos is not None and not path.exists():
            raise ConditionError(
                f"condition {self.name} needs models trained on {self.demos} demonstrations at {path}; "
                f"train them with `patchdata train all --session SESSION --demos {self.demos} --out {path}`"
            )
        super().check_models(root, task, extra, camera_size)

    def check_render_size(self, path: Path, camera_size: int) -> None:
        """The learned skill must read images of ``camera_size`` (a scripted expert reads none)."""
        if not self.learned:
            return
        from patchdata.models.specs import SkillSpec, SkillSpecError

        try:
            SkillSpec.from_bundle_config(_read(path / self.skill_part)["config"]).check_render_size(camera_size)
        except SkillSpecError as exc:
            raise ConditionError(f"{path / self.skill_part}: {exc}") from None

    def _load(self, path: Path):
        from eval.learned import HybridModels

        if self.skill_part != "skill":
            return HybridModels.load(path, self.skill_part)
        return HybridModels.load(path, expert=self.expert)

    def episode_hooks(self, task: Task, models, seed: int, trial: int, max_steps: int = MAX_STEPS) -> EpisodeHooks:
        """Algorithm 2's guard, hand-over and finisher (:class:`eval.hybrid.HybridHooks`)."""
        from eval.hybrid import HybridHooks

        hooks = HybridHooks(task, models, seed=seed, trial=trial)
        return EpisodeHooks(task.spec.make_planner, hooks.guard, hooks.handover, hooks.finisher, max_steps, hooks.summary)


@dataclass(frozen=True)
class HybridPaper(Hybrid):
    """Algorithm 2 with the paper's skill formulation (the bundle's ``skill_paper`` part)."""

    key = "hybrid-paper"
    summary = "Algorithm 2 with the paper's skill formulation (VAE z + eef pose -> random forest: part skill_paper)"
    variant = "paper"
    sweep = False
    parts = ("failure_map", "initiation", "skill_paper")
    skill_part = "skill_paper"
    missing_hint = " (train all writes it unless --no-paper-skill was given; retrain the bundle without it)"

    def hint(self, missing: list[str]) -> str:
        """A bundle without ``skill_paper`` is told how to get one."""
        return self.missing_hint if "skill_paper" in missing else ""


@dataclass(frozen=True)
class _ScriptedSkill(Hybrid):
    """Diagnostic: Algorithm 2 with a scripted expert in the skill's place
    (:class:`eval.learned.ExpertSkill`, without DART noise); not a registered condition itself."""

    learned = False
    sweep = False


@dataclass(frozen=True)
class ExpertObserved(_ScriptedSkill):
    """The observation-only demonstrator in the skill's place: what a perfect copy of the
    demonstrations can do."""

    key = variant = "expert-observed"
    summary = "diagnostic: Algorithm 2 with the observation-only demonstrator in the skill's place"
    expert = "observed"


@dataclass(frozen=True)
class ExpertTrue(_ScriptedSkill):
    """The scripted expert on the simulator's true state in the skill's place: the pipeline's
    ceiling, not deployable."""

    key = variant = "expert-true"
    summary = "diagnostic: the scripted expert on the true state in the skill's place (the ceiling; not deployable)"
    expert = "true"
    deployable = False


@dataclass(frozen=True)
class DMP(Condition):
    """The planner grasps and lifts, the DMP transports and inserts (paper V-A)."""

    key = "dmp"
    summary = "the planner grasps and lifts (the task's pick_phases), the DMP transports and inserts"
    kind = "dmp"
    parts = ("dmp",)
    missing_hint = " (train all with --full-demo-session DIR adds the DMP and imitation policy)"

    def _load(self, path: Path):
        from eval.learned import DMPModels

        return DMPModels.load(path / "dmp")

    def episode_hooks(self, task: Task, models, seed: int, trial: int, max_steps: int = MAX_STEPS) -> EpisodeHooks:
        """The planner's plan cut to the grasp, then the DMP once the plan is done."""
        from patchdata.runner import keep_pick

        pick = keep_pick(task)
        grasp: dict = {}

        def guard(plan, obs, rollout):
            if plan is not None:
                grasp.update(plan.grasp)
            return pick(plan, obs, rollout)

        def finisher(reason: str):
            return models.dmp(place_yaw=grasp.get("place_yaw_rad")) if reason == FinishReason.PLAN_DONE else None

        return EpisodeHooks(task.spec.make_planner, guard, None, finisher, max_steps)


@dataclass(frozen=True)
class Imitation(Condition):
    """A whole-task imitation policy from the start (the bundle's ``imitation`` part)."""

    key = "imitation"
    summary = "a whole-task imitation policy from the start (part imitation of a train all bundle, or a bare imitation bundle)"
    kind = "imitation"
    parts = ("imitation",)
    missing_hint = DMP.missing_hint
    policy_types: ClassVar[tuple[str, ...]] = ("imitation-forest", "imitation-lerobot")
    """Model types of a bare policy bundle (``patchdata train imitation``) --models may name."""

    def policy_path(self, path: Path) -> Path:
        """The policy's directory: ``path`` itself for a bare policy bundle, else its ``imitation`` part."""
        return path if _read(path)["model_type"] in self.policy_types else path / "imitation"

    def check_models(self, root: Path, task: str, extra: list[Path] | None = None, camera_size: int | None = None) -> None:
        """As :meth:`Condition.check_models` for a ``train all`` bundle; a bare policy bundle is
        checked for its task and render size only."""
        doc = _read(Path(root))
        if doc["model_type"] not in (*self.policy_types, "hybrid"):
            raise ConditionError(
                f"{root} is a {doc['model_type']} bundle; condition {self.name} needs a bundle written by "
                "`patchdata train all` or by `patchdata train imitation`"
            )
        if doc["model_type"] not in self.policy_types:
            return super().check_models(root, task, extra, camera_size)
        trained_on = {s.get("task") for s in doc.get("sessions", []) if s.get("task")}
        if trained_on and task not in trained_on:
            raise ConditionError(f"{root} was trained on {', '.join(sorted(trained_on))} sessions, not {task}; evaluate it on that task or train on {task}")
        if camera_size is not None:
            self.check_render_size(Path(root), camera_size)

    def check_render_size(self, path: Path, camera_size: int) -> None:
        """The policy must read images of ``camera_size`` (its spec's size)."""
        from patchdata.models.specs import SkillSpecError, load_spec

        policy = self.policy_path(path)
        try:
            load_spec(policy).check_render_size(camera_size)
        except SkillSpecError as exc:
            raise ConditionError(f"{policy}: {exc}") from None

    def _load(self, path: Path):
        from eval.learned import ImitationModels

        return ImitationModels.load(self.policy_path(path))

    def episode_hooks(self, task: Task, models, seed: int, trial: int, max_steps: int = MAX_STEPS) -> EpisodeHooks:
        """No planner: the policy acts from the first step."""
        return EpisodeHooks(None, finisher=lambda reason: models.policy(), finisher_max_steps=max_steps)


CONDITIONS: dict[str, type[Condition]] = {cls.key: cls for cls in (Planner, Hybrid, HybridPaper, ExpertObserved, ExpertTrue, DMP, Imitation)}
"""Condition name -> class, in the order ``patchdata eval --help`` lists them."""


def condition_names() -> list[str]:
    """Every accepted name form: the registry's, with ``<name>-N`` after each sweepable one."""
    out = []
    for key, cls in CONDITIONS.items():
        out.append(key)
        if cls.sweep:
            out.append(f"{key}-N")
    return out


def describe_conditions() -> str:
    """The registry as a table for ``--help``."""
    rows = []
    for key, cls in CONDITIONS.items():
        rows.append((key, cls.summary))
        if cls.sweep:
            rows.append((f"{key}-N", "the same with the models trained on the first N demonstrations (BUNDLE/sweep/demos-N)"))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"  {k.ljust(width)}  {text}" for k, text in rows)


def parse_condition(name: str) -> Condition:
    """A registered name (:data:`CONDITIONS`), or ``<name>-N`` for a sweepable one (``hybrid-N``)."""
    name = name.strip()
    if name in CONDITIONS:
        return CONDITIONS[name](name)
    match = _SWEEP.match(name)
    if match is not None and match.group("base") in CONDITIONS and CONDITIONS[match.group("base")].sweep:
        return CONDITIONS[match.group("base")](name, int(match.group("demos")))
    forms = [f"{n} (N demonstrations)" if n.endswith("-N") else n for n in condition_names()]
    raise ConditionError(f"unknown condition {name!r}; use {', '.join(forms[:-1])} or {forms[-1]}")
