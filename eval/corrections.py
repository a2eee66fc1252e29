"""Corrections (DAgger): the learned skill drives, the observation-only demonstrator labels;
HG-DAgger: the learned skill drives, a person takes over where it goes wrong.

``patchdata record --mode corrections --models BUNDLE`` records ordinary session episodes of
the hybrid controller (Algorithm 2, :class:`eval.hybrid.HybridHooks`) with ``BUNDLE``'s failure
map, initiation set and observation skill: plan on the approximate model, check the plan
against the failure map, replan to a sample of the initiation set (or hand over after an
unexpected transition), and then the learned skill acts. While it acts, every frame is
labelled with the action the observation-only demonstrator would take for that same
observation (:func:`patchdata.experts.observed.search_action`, a memoryless function of the
skill's observation row, with its own touch-down latch):

* the frame's **intended** action (the training label) is the demonstrator's;
* its **executed** action is the skill's (the learner drives; no DART noise while it does);
* its phase is ``skill_corrected`` (:attr:`patchdata.vocabulary.Phase.SKILL_CORRECTED`), so
  ``patchdata view`` shows who drove: the learner, labelled by the demonstrator.

**HG-DAgger** (``--expert keyboard`` or ``spacemouse``): a person watches instead, in the
teleoperation viewer, and labels only where it matters (:class:`patchdata.experts.takeover.TakeoverExpert`):

* while the skill drives, its frames are ``skill``: executed = intended = the skill's action,
  no DART noise, and no label (nobody said what it should have done);
* Shift+T takes over: the person drives, the frames are ``expert_takeover``
  (:attr:`patchdata.vocabulary.Phase.EXPERT_TAKEOVER`), intended = the person's action (the
  label), executed = the same with DART noise on each operator step (``--noise`` bounds it,
  ``--teleop-noise-fraction`` scales it to the step, as in a demonstration);
* Shift+G hands back; the skill goes on from there (it saw the person's observations, so its
  touch-down latch is what it would be had it driven). Enter ends the episode.

The summary's ``corrected_frames`` counts the labelled frames (the demonstrator's, or the
person's), ``takeovers`` and ``skill_frames`` the rest of a person's episode. ``train`` learns
from the labelled frames only, one weight per frame like a demonstration's: the skill-driven
frames of an HG-DAgger episode are read only so the skill's touch-down latch replays over the
whole of its part of the episode, as it ran live (docs/training.md).

The planner's part of the episode is exactly the hybrid's (phases ``plan`` and ``replan``).
The rollout loop logs ``Command.action`` as the intended action and
``Controller.execute(action, noise)`` as the executed one, so :class:`CorrectedSkill` fits
the data contract unchanged. The episodes are recorded by the recorder itself
(:func:`recorders.record.record_session` with this module's runner): same lock, manifest
(``config.mode: corrections``, ``config.models``), ``--resume``, ``--workers`` and derived
views. ``patchdata train skill`` / ``train all`` use the ``skill_corrected`` frames beside the
demonstrations' ``expert_skill`` frames (docs/training.md).

Usage::

    check_bundle(Path("models/patch-21"), "shape-insertion-v0")
    config = RecorderConfig(mode="corrections", models="models/patch-21", expert="observed", noise=0.0, episodes=21)
    record_corrections(Path("datasets/corrections-21"), config)
    person = RecorderConfig(mode="corrections", models="models/patch-21", expert="keyboard", episodes=7)
    record_corrections(Path("datasets/hg-dagger-7"), person)      # a person at the viewer window
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from eval.conditions import MAX_STEPS
from eval.hybrid import HybridHooks
from patchdata.control import Command, Controller
from patchdata.episode import run_episode
from patchdata.rollout import Rollout
from patchdata.runner import episode_metadata, logged_episode
from patchdata.vocabulary import Phase
from recorders.config import PERSON_EXPERTS, RecorderConfig, episode_start
from recorders.episode import EpisodeRunner, episode_summary

if TYPE_CHECKING:
    from patchdata.experts.takeover import TakeoverExpert
    from patchdata.tasks.base import Observation, Task


class CorrectionsError(ValueError):
    """A bundle or option cannot record corrections; the message says why and the fix (one line)."""


def check_bundle(path: Path, task: str, person: bool = False) -> None:
    """CorrectionsError (one line) unless ``path`` is a ``train all`` bundle of ``task`` whose
    skill is the observation formulation (the one the demonstrator's labels are for); with a
    ``person`` labelling (HG-DAgger) either formulation will do."""
    from eval.conditions import ConditionError, parse_condition
    from patchdata.models.bundle import BundleError, read_config
    from patchdata.models.specs import SkillSpec, SkillSpecError

    path = Path(path)
    try:
        doc = read_config(path)
        if doc["model_type"] != "hybrid":
            raise CorrectionsError(f"{path} is a {doc['model_type']} bundle; --mode corrections needs a bundle written by `patchdata train all`")
        if "skill" not in set(doc.get("parts", [])):
            raise CorrectionsError(f"{path} has no skill part; --mode corrections needs a `patchdata train all` bundle with the learned skill")
        spec = SkillSpec.from_bundle_config(read_config(path / "skill")["config"])
    except (BundleError, SkillSpecError) as exc:
        raise CorrectionsError(str(exc)) from None
    if spec.inputs != "observation" and not person:
        raise CorrectionsError(
            f"{path}'s skill is the {spec.inputs!r} formulation; the demonstrator labels the observation skill's rows: "
            "train the bundle with --skill-inputs observation (the default)"
        )
    try:
        parse_condition("hybrid").check_models(path, task)
    except ConditionError as exc:
        raise CorrectionsError(str(exc)) from None


class CorrectedSkill(Controller):
    """The learned skill driving, every frame labelled by the observation-only demonstrator.

    :meth:`act` asks the skill for its command and the demonstrator
    (:func:`patchdata.experts.observed.search_action`) for its action on the same observation,
    and returns the demonstrator's as the intended action; :meth:`execute` returns the skill's.
    It ends when the skill does.
    """

    phase = Phase.SKILL_CORRECTED
    noisy = False

    def __init__(self, skill: Controller, search=None) -> None:
        from patchdata.experts.observed import SearchConfig

        self.skill = skill
        self.search = search or SearchConfig()
        self.frames = 0
        self._executed: np.ndarray | None = None
        self._key = ""
        self._held = None
        self._latch = None

    @property
    def cameras(self) -> tuple[str, ...]:  # type: ignore[override]
        return tuple(self.skill.cameras)

    def start(self, task: "Task", obs: "Observation") -> None:
        """Start the skill, and a fresh touch-down latch for the demonstrator."""
        from patchdata.models.features import TouchDown

        self.skill.start(task, obs)
        self._key, self._held = task.target_key(), task.held_object()
        self._latch = TouchDown()
        self.frames = 0

    def act(self, obs: "Observation", images: dict[str, np.ndarray]) -> Command | None:
        """The demonstrator's action as the intended one; the skill's is kept for :meth:`execute`."""
        from patchdata.experts.observed import search_action

        out = self.skill.act(obs, images)
        if out is None:
            return None
        if not isinstance(out, Command):  # a skill never checkpoints; pass anything else through
            return out
        _, label = search_action(obs, self._key, self._held, self._latch, self.search)
        self._executed = np.asarray(out.action, dtype=float)
        self.frames += 1
        return Command(np.asarray(label, dtype=float), self.phase)

    def execute(self, action: np.ndarray, noise) -> np.ndarray:
        """The skill's action for this step (the learner drives), never noised."""
        if self._executed is None:
            raise RuntimeError("execute() before act()")
        return self._executed

    def decisions(self):
        """The skill's decisions."""
        return self.skill.decisions()

    def summary(self) -> dict:
        """The number of corrected frames, with the skill's own summary."""
        return {**self.skill.summary(), "corrected_frames": self.frames}


class CorrectionModels:
    """A bundle's hybrid models whose skill is wrapped in :class:`CorrectedSkill`, or with a
    ``person`` (``person(skill)`` -> a :class:`~patchdata.experts.takeover.TakeoverExpert`)
    in the person's take-over (:class:`eval.hybrid.HybridModels`)."""

    def __init__(self, models, search=None, person: Callable[[Controller], "TakeoverExpert"] | None = None) -> None:
        self.models = models
        self.threshold = models.threshold
        self.search = search
        self.person = person
        self.skills: list = []
        """The skills handed out since the last :meth:`reset` (one an episode)."""

    def plan_failure(self, plan, obs, target_key: str):
        """The bundle's failure map along the plan."""
        return self.models.plan_failure(plan, obs, target_key)

    def sample_goal(self, obs, target_key: str, rng):
        """A sample of the bundle's initiation set."""
        return self.models.sample_goal(obs, target_key, rng)

    def skill(self) -> Controller:
        """The bundle's skill, labelled by the demonstrator or watched by the person."""
        skill = self.person(self.models.skill()) if self.person is not None else CorrectedSkill(self.models.skill(), self.search)
        self.skills.append(skill)
        return skill

    def reset(self) -> None:
        """Forget the skills of the last episode."""
        self.skills = []

    def corrected_frames(self) -> int:
        """Labelled frames of this episode: the ones the skill drove under the demonstrator's
        labels, or the ones the person drove."""
        return sum(s.person_frames if self.person is not None else s.frames for s in self.skills)

    def person_summary(self) -> dict:
        """Take-overs and the frames the skill drove unlabelled (a person's episode), for its summary."""
        return {
            "takeovers": sum(s.takeovers for s in self.skills),
            "skill_frames": sum(s.skill_frames for s in self.skills),
            "ended": next((s.ended for s in reversed(self.skills) if s.ended), ""),
        }

    def close(self) -> None:
        """Close the person's windows and devices of this episode (an episode stopped by its step limit leaves them open)."""
        for s in self.skills:
            if hasattr(s, "close"):
                s.close()


class CorrectionsRunner(EpisodeRunner):
    """Runs and logs corrections episodes (module docstring); a drop-in for the recorder's
    :class:`recorders.episode.EpisodeRunner`."""

    def __init__(self, task: "Task", config: RecorderConfig, viewer=None, device=None) -> None:
        from eval.learned import HybridModels

        super().__init__(task, config, viewer=viewer, device=device)  # the bundle is checked once, by record_corrections
        self.person = config.expert in PERSON_EXPERTS
        """HG-DAgger: a person watches and takes over (module docstring)."""
        self.models = CorrectionModels(HybridModels.load(Path(config.models)), search=config.demonstrator, person=self._person if self.person else None)

    def _person(self, skill: Controller) -> "TakeoverExpert":
        """The person watching ``skill``: the configured device and its window, or the given
        device object (a script) without a window."""
        from patchdata.experts.takeover import TakeoverExpert

        device = self.device if self.device is not None else self.config.expert
        return TakeoverExpert(self.task, skill, device=device, config=self.config.teleop, viewer=self.device is None)

    def run(self, episode: int, path: Path, attachments: dict[str, bytes]) -> dict:
        """Record one corrections episode into ``path``; returns its summary."""
        cfg, task = self.config, self.task
        trial, seed = episode_start(cfg, episode, task.n_trials)
        metadata = episode_metadata(task, episode, trial, seed, cfg.mode, models=cfg.models)
        self.models.reset()
        hooks = HybridHooks(task, self.models, seed=seed, trial=trial, executor=self.executor)

        def run(sink):
            # the person's steps get DART noise; the demonstrator only labels, so the skill drives unnoised
            rollout = Rollout(task, self.detector, writer=sink, noise=cfg.noise if self.person else 0.0)
            try:
                return run_episode(
                    rollout,
                    trial,
                    seed,
                    task.spec.make_planner,
                    self.executor,
                    guard=hooks.guard,
                    handover=hooks.handover,
                    finisher=hooks.finisher,
                    # a person's take-overs are bounded by their time each (the skill by its own budget)
                    finisher_max_steps=None if self.person else MAX_STEPS,
                )
            finally:
                self.models.close()

        def summarize(result) -> dict:
            return {
                **episode_summary(episode, result),
                "demo": False,  # not a demonstration: the learned skill drove, corrected where labelled
                "corrected_frames": self.models.corrected_frames(),
                **(self.models.person_summary() if self.person else {}),
                "finisher": result.finisher,
                "finisher_steps": result.finisher_steps,
                **hooks.summary(),
            }

        return logged_episode(path, task, metadata, run, summarize, attachments, self.viewer)


def record_corrections(
    root: Path,
    config: RecorderConfig,
    resume: bool = False,
    workers: int = 1,
    on_episode=None,
    on_rebuild=None,
    viewer=None,
    command: str | None = None,
    device=None,
):
    """Record (or resume) a corrections session with the recorder's machinery; returns its
    :class:`recorders.record.Progress`. CorrectionsError (one line) for a bundle that cannot
    drive, before anything is written. ``device`` (a person's session only) drives the person
    instead of the configured device, without a window: a scripted
    :class:`~patchdata.experts.teleop_keys.KeyboardDevice` (the tests)."""
    from recorders.record import record_session

    if config.mode != "corrections":
        raise CorrectionsError(f"record_corrections records --mode corrections sessions, not {config.mode}")
    person = config.expert in PERSON_EXPERTS
    if person and workers != 1:
        raise CorrectionsError(f"a person watches one episode at a time: record --expert {config.expert} corrections with --workers 1, not {workers}")
    if device is not None and not person:
        raise CorrectionsError(f"a device drives a person's take-overs; --expert {config.expert} has none")
    check_bundle(Path(config.models), config.task, person=person)
    return record_session(
        Path(root),
        config,
        resume=resume,
        workers=workers,
        on_episode=on_episode,
        on_rebuild=on_rebuild,
        viewer=viewer,
        command=command,
        runner=functools.partial(CorrectionsRunner, device=device) if device is not None else CorrectionsRunner,
    )
