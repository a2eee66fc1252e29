"""One episode of Algorithm 1: plan, execute, label every transition, and at the first
unexpected transition let the expert finish with DART noise. Every control step is logged.

In ``full-demo`` mode the planner only grasps and lifts the piece; the expert then carries
it and inserts it the whole way (the data the DMP and imitation baselines learn from).

Usage::

    runner = EpisodeRunner(task, planner, RecorderConfig())
    summary = runner.run(episode=0, path=Path("episodes/episode_000000.mcap"), attachments={})
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from patchdata.anomaly import AnomalyDetector
from patchdata.experts import DartNoise, ScriptedInsertionExpert
from patchdata.planning import make_planner
from patchdata.planning.executor import ExecutorConfig, execute_plan
from patchdata.planning.plan import NoPlanError, Plan
from patchdata.tasks.base import Task
from recorders.config import RecorderConfig, episode_seed, episode_trial
from patchdata.dataset.mcap_episode import EpisodeWriter, Frame

if TYPE_CHECKING:
    from patchdata.viewer.live import LiveViewer

FULL_DEMO_PLAN_PHASES = ("approach", "descend", "grasp", "lift")


def make_expert(task: Task, config: RecorderConfig):
    """The expert that finishes an episode after a model failure."""
    if config.expert == "scripted":
        if not hasattr(task, "piece_pose"):
            raise ValueError(f"the scripted expert is written for shape-insertion, not {task.task_id}")
        from patchdata.experts.scripted import ExpertConfig

        return ScriptedInsertionExpert(task, ExpertConfig(max_steps=config.max_expert_steps))
    from patchdata.experts.teleop import TeleopExpert

    return TeleopExpert(task, device=config.expert, max_steps=config.max_expert_steps)


class StepLog:
    """Turns (action, observation-after) callbacks into frames of (observation-before, action)."""

    def __init__(self, task: Task, writer: EpisodeWriter) -> None:
        self.task = task
        self.writer = writer
        self.index = 0
        self.phase = "plan"
        self.waypoint = -1
        self._pending = self._snapshot()

    def _snapshot(self) -> dict:
        task = self.task
        obs = task.observe()
        poses = {"eef": (obs.eef_pos, obs.eef_quat)}
        for key, pose in task.true_objects().items():
            poses[f"true/{key}"] = (pose.position, np.array(pose.quat))
        for key, pose in obs.objects.items():
            poses[f"perceived/{key}"] = (pose.position, np.array(pose.quat))
        return {
            "images": {camera: task.render(camera) for camera in task.cameras.cameras},
            "obs": obs,
            "poses": poses,
            "sim": task.simulator_state(),
            "anomaly": False,
        }

    def mark_anomaly(self) -> None:
        """Flag the pending frame: its observation is the unexpected state."""
        self._pending["anomaly"] = True

    def record(self, intended: np.ndarray, executed: np.ndarray) -> None:
        """Write the frame of the step just taken, then observe for the next one."""
        p = self._pending
        obs = p["obs"]
        self.writer.write_frame(Frame(
            index=self.index,
            images=p["images"],
            state=obs.state_vector(),
            eef_pos=obs.eef_pos,
            eef_quat=obs.eef_quat,
            gripper_width=obs.gripper_width,
            contact=obs.contact,
            force=obs.force,
            joint_pos=obs.joint_pos,
            intended=np.asarray(intended, dtype=np.float32),
            executed=np.asarray(executed, dtype=np.float32),
            phase=self.phase,
            waypoint_index=self.waypoint,
            anomaly=p["anomaly"],
            sim_state=p["sim"],
            poses=p["poses"],
        ))
        self.index += 1
        self._pending = self._snapshot()


class EpisodeRunner:
    """Runs and logs episodes of one task with one planner and detector.

    With a ``viewer`` (:class:`patchdata.viewer.live.LiveViewer`) every episode is also
    streamed live to a Rerun viewer: the MCAP writer is wrapped so each write goes to both.
    """

    def __init__(self, task: Task, config: RecorderConfig, detector: AnomalyDetector | None = None, executor: ExecutorConfig | None = None, viewer: LiveViewer | None = None) -> None:
        self.task = task
        self.viewer = viewer
        self.config = config
        self.detector = detector or AnomalyDetector()
        self.executor = executor or ExecutorConfig(stop_on_unexpected=config.mode == "patch")
        self.task_name = task.task_id.rsplit("-v", 1)[0]

    def run(self, episode: int, path: Path, attachments: dict[str, bytes]) -> dict:
        """Record one episode into ``path``; returns its summary."""
        cfg = self.config
        task = self.task
        trial = episode_trial(episode, task.n_trials)
        seed = episode_seed(cfg, episode)
        task.reset(trial=trial, seed=seed)
        planner = make_planner(self.task_name, seed)
        metadata = {"episode": episode, "trial": trial, "seed": seed, "task": task.task_id, "description": task.describe_trial(trial), "mode": cfg.mode}
        with EpisodeWriter(path, fps=task.config.control_freq, metadata=metadata, attachments=attachments) as writer:
            if self.viewer is not None:
                writer = self.viewer.tee(writer, metadata)
            log = StepLog(task, writer)
            writer.write_phase(0, "plan")
            transitions = []
            summary_extra: dict = {}
            try:
                plan = planner.plan(task.observe())
            except NoPlanError as exc:
                plan = None
                summary_extra = {"no_plan": exc.reason, "no_plan_message": str(exc)}
            if plan is not None:
                if cfg.mode == "full-demo":
                    plan = dataclasses.replace(plan, waypoints=tuple(wp for wp in plan.waypoints if wp.phase in FULL_DEMO_PLAN_PHASES))
                writer.write_plan(0, plan.to_dict())
                transitions = self._execute(plan, log, writer)
            unexpected = [t for t in transitions if t.unexpected]
            demo = bool(unexpected) if cfg.mode == "patch" else plan is not None
            if demo:
                self._demonstrate(log, writer, np.random.default_rng([seed, 7]))
            outcome = task.outcome()
            writer.write_phase(log.index, "done", outcome.outcome)
            summary = {
                "episode": episode,
                "trial": trial,
                "seed": seed,
                "frames": log.index,
                "outcome": outcome.outcome,
                "reason": outcome.reason,
                "details": outcome.details,
                "transitions": len(transitions),
                "unexpected": len(unexpected),
                "demo": demo,
                "status": "complete",
                **summary_extra,
            }
            writer.write_summary(log.index, summary)
        return summary

    def _execute(self, plan: Plan, log: StepLog, writer: EpisodeWriter) -> list:
        done: list = []
        waypoints = plan.waypoints
        log.waypoint = waypoints[0].index if waypoints else -1

        def on_step(action, obs):
            log.record(action, action)

        def on_transition(wp, transition, obs):
            done.append(transition)
            if transition.unexpected:
                log.mark_anomaly()
            writer.write_transition(log.index, wp.index, wp.phase, transition.to_dict())
            if len(done) < len(waypoints):
                log.waypoint = waypoints[len(done)].index

        execute_plan(self.task, plan, self.detector, self.executor, on_step=on_step, on_transition=on_transition)
        return done

    def _demonstrate(self, log: StepLog, writer: EpisodeWriter, rng: np.random.Generator) -> None:
        expert = make_expert(self.task, self.config)
        noise = DartNoise(self.config.noise, rng)
        log.waypoint = -1
        current = None
        for intended, segment in expert.actions():
            phase = f"expert_{segment}"
            if phase != current:
                writer.write_phase(log.index, phase)
                log.phase = current = phase
            executed = noise.apply(intended)
            self.task.step(executed)
            log.record(intended, executed)


    def config_attachment(self) -> dict[str, bytes]:
        """Everything that configures an episode, as the MCAP attachment ``config.json``."""
        payload = {
            "recorder": self.config.to_dict(),
            "task": self.task.config.to_dict(),
            "detector": self.detector.model.to_dict(),
            "executor": dataclasses.asdict(self.executor),
        }
        return {"config.json": json.dumps(payload, indent=2, default=str).encode()}
