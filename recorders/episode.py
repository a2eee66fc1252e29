"""One recorded episode: the paper's Algorithm 1 on the rollout loop, logged to MCAP.

Plan on the approximate model, execute, label every transition; at the first unexpected
transition the plan stops and the expert finishes the task from that state, with DART noise
on every executed action. Every control step is logged (:mod:`patchdata.rollout`).

* ``patch`` mode (Algorithm 1): the expert takes over at the first unexpected transition.
  An episode without a plan (the planner found none, e.g. the obstacle too close to the
  piece) is a model failure at the start state: the expert does the whole task from there,
  as the paper's operator would.
* ``full-demo`` mode: the planner only grasps and lifts the piece (the task's
  ``pick_phases``) and the expert carries and inserts it the whole way -- the data the DMP and
  imitation baselines learn from. Without a plan the expert grasps too.

A human expert (``keyboard``, ``spacemouse``: :class:`patchdata.experts.teleop.TeleopExpert`)
is told why it takes over (:class:`~patchdata.experts.teleop.Handover`: the unexpected
transition, the missing plan, or the end of the grasp in full-demo mode) and continues the
gripper command the plan left. Its demonstration is reviewed: the rollout keeps it only when
the person accepts it, and the episode summary says ``review: accepted`` or ``discarded``
(with ``redos``); a discarded episode keeps its plan part and ends in the hand-over state.

Usage::

    config = RecorderConfig()
    task = make_task(config)
    runner = EpisodeRunner(task, config)
    summary = runner.run(episode=0, path=Path("episodes/episode_000000.mcap"), attachments={})
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import TYPE_CHECKING

from patchdata.anomaly import AnomalyDetector, Transition
from patchdata.control import Controller, GeneratorController
from patchdata.experts.teleop import Handover
from patchdata.planning.executor import ExecutorConfig
from patchdata.planning.plan import Plan
from patchdata.episode import EpisodeResult, run_episode
from patchdata.rollout import Rollout
from patchdata.runner import episode_metadata, keep_pick, logged_episode
from patchdata.tasks.base import Observation, Task
from patchdata.vocabulary import FinishReason
from recorders.config import SCRIPTED_EXPERTS, RecorderConfig, episode_start

if TYPE_CHECKING:
    from patchdata.viewer.live import LiveViewer


def make_task(config: RecorderConfig) -> Task:
    """The task ``config`` records (:func:`patchdata.tasks.make_task`: its cameras at
    ``camera_size``, its obstacle setting where the task supports one)."""
    from patchdata.tasks import make_task as make

    return make(config.task, camera_size=config.camera_size, obstacle=config.obstacle)


def make_expert(task: Task, config: RecorderConfig, handover: Handover | None = None, device=None) -> Controller:
    """The expert that finishes an episode after a model failure, as a controller.

    A human expert opens ``config.expert``'s device and the viewer window, unless ``device``
    is given: then that device object (e.g. a :class:`~patchdata.experts.teleop_keys.KeyboardDevice`
    fed by a script) drives it without a window.
    """
    if config.expert == "scripted":
        expert = task.spec.make_expert(task)
        return GeneratorController(expert.actions)
    if config.expert == "observed":
        expert = task.spec.make_observed_expert(task, search=config.demonstrator)
        return GeneratorController(expert.actions)
    from patchdata.experts.teleop import TeleopExpert

    return TeleopExpert(task, device=device or config.expert, config=config.teleop, handover=handover, viewer=device is None)


@dataclasses.dataclass(frozen=True)
class Algorithm1:
    """The hooks of Algorithm 1 on :func:`patchdata.episode.run_episode` (module docstring).

    ``rollout`` (when given) tells a human expert why it takes over and which gripper
    command the plan left; ``device`` replaces the configured teleoperation device.
    """

    task: Task
    config: RecorderConfig
    rollout: Rollout | None = None
    device: object | None = None

    def guard(self, plan: Plan | None, obs: Observation, rollout: Rollout) -> Plan | None:
        """Full-demo mode keeps only the grasp of the plan."""
        if self.config.mode != "full-demo":
            return plan
        return keep_pick(self.task)(plan, obs, rollout)

    def handover(self, transition: Transition) -> bool:
        """Patch mode stops the plan at the first unexpected transition."""
        return self.config.mode == "patch" and transition.unexpected

    def finisher(self, reason: str) -> Controller | None:
        """The expert, where Algorithm 1 asks for a demonstration."""
        wanted = (FinishReason.HANDOVER, FinishReason.NO_PLAN) if self.config.mode == "patch" else (FinishReason.PLAN_DONE, FinishReason.NO_PLAN)
        if reason not in wanted:
            return None
        return make_expert(self.task, self.config, self.handover_info(reason), self.device)

    def handover_info(self, reason: str) -> Handover:
        """Why the expert takes over, from what the rollout saw."""
        rollout = self.rollout
        transition = rollout.transitions[-1] if rollout is not None and reason == FinishReason.HANDOVER and rollout.transitions else None
        last_action = rollout.last_action if rollout is not None else None
        return Handover.after(reason, self.task, transition, last_action)


def record_episode(rollout: Rollout, trial: int, seed: int, config: RecorderConfig, executor: ExecutorConfig | None = None, device=None) -> EpisodeResult:
    """Run one Algorithm 1 episode of ``trial`` with ``seed`` on ``rollout``.

    ``device`` drives a human expert instead of the configured device (see :func:`make_expert`).
    """
    hooks = Algorithm1(rollout.task, config, rollout, device)
    return run_episode(
        rollout,
        trial,
        seed,
        rollout.task.spec.make_planner,
        executor,
        guard=hooks.guard,
        handover=hooks.handover,
        finisher=hooks.finisher,
        finisher_max_steps=config.max_expert_steps if config.expert in SCRIPTED_EXPERTS else None,
    )


def episode_summary(episode: int, result: EpisodeResult) -> dict:
    """The episode's summary record (MCAP ``/episode/summary`` and the manifest)."""
    summary = {
        "episode": episode,
        "trial": result.trial,
        "seed": result.seed,
        "frames": result.frames,
        "outcome": result.outcome.outcome,
        "reason": result.outcome.reason,
        "details": result.outcome.details,
        "transitions": len(result.transitions),
        "unexpected": result.n_unexpected,
        "demo": result.finisher is not None and result.finisher_steps > 0,
        "status": "complete",
    }
    if result.review is not None:
        summary["review"] = result.review
        summary["redos"] = result.redos
    if result.no_plan is not None:
        summary["no_plan"] = result.no_plan["reason"]
        summary["no_plan_message"] = result.no_plan["message"]
    return summary


class EpisodeRunner:
    """Runs and logs episodes of one task with one detector and executor.

    With a ``viewer`` (:class:`patchdata.viewer.live.LiveViewer`) every episode is also
    streamed live to a Rerun viewer: the MCAP writer is wrapped so each write goes to both.
    """

    def __init__(
        self,
        task: Task,
        config: RecorderConfig,
        detector: AnomalyDetector | None = None,
        executor: ExecutorConfig | None = None,
        viewer: LiveViewer | None = None,
        device=None,
    ) -> None:
        self.task = task
        self.device = device
        """A teleoperation device object to use instead of the configured one (see :func:`make_expert`)."""
        self.viewer = viewer
        self.config = config
        self.detector = detector or AnomalyDetector()
        self.executor = executor or ExecutorConfig()

    def run(self, episode: int, path: Path, attachments: dict[str, bytes]) -> dict:
        """Record one episode into ``path``; returns its summary."""
        cfg, task = self.config, self.task
        trial, seed = episode_start(cfg, episode, task.n_trials)
        metadata = episode_metadata(task, episode, trial, seed, cfg.mode)

        def run(sink) -> EpisodeResult:
            return record_episode(Rollout(task, self.detector, writer=sink, noise=cfg.noise), trial, seed, cfg, self.executor, self.device)

        return logged_episode(path, task, metadata, run, lambda result: episode_summary(episode, result), attachments, self.viewer)

    def config_attachment(self) -> dict[str, bytes]:
        """Everything that configures an episode, as the MCAP attachment ``config.json``."""
        payload = {
            "recorder": self.config.to_dict(),
            "task": self.task.config.to_dict(),
            "detector": self.detector.model.to_dict(),
            "executor": dataclasses.asdict(self.executor),
        }
        return {"config.json": json.dumps(payload, indent=2, default=str).encode()}
