"""The one rollout loop every controller runs on.

:class:`Rollout` holds a task, the anomaly detector and (optionally) an episode writer. Its
:meth:`Rollout.run` asks a :class:`~patchdata.control.Controller` for actions, steps the task
with them (DART noise on the executed action for demonstrating controllers), observes, logs
each frame (the observation *before* the action, the intended and the executed action),
labels each plan transition at the controller's :class:`~patchdata.control.Checkpoint`, logs
decisions and phase changes, and stops when the controller is done, a step budget runs out,
or the ``handover`` hook says so after a labelled transition.

The episode skeleton built on it -- reset, plan, guard, execute, finish, judge -- is
:func:`patchdata.episode.run_episode`; the task checkpoint and the buffer of a reviewed take
are :mod:`patchdata.takes`.

**Reviewed takes.** A controller whose ``review`` attribute is true (a person
demonstrating, :mod:`patchdata.experts.teleop`) runs as a *take*: the loop checkpoints the
task (:class:`~patchdata.takes.TaskCheckpoint`) and buffers everything the take logs instead of writing it.
The controller gives its verdict as a :class:`~patchdata.control.Decision` of kind
``DecisionKind.REVIEW`` with ``{"verdict": "accept" | "discard" | "redo"}`` (a
:class:`~patchdata.vocabulary.Verdict`): *accept* writes the
buffered frames and ends the take; *discard* drops them, puts the task back into the state
the take started from and ends it (the episode keeps what came before, e.g. the plan part);
*redo* drops them, puts the task back and starts the controller again from that state. A
take the controller ends without a verdict is accepted. The review decision itself is
logged, outside the buffer, at the frame the take started from, so an episode file says how
its demonstration was judged. :attr:`SegmentResult.review` and :attr:`SegmentResult.redos`
report it.

Usage::

    rollout = Rollout(task, AnomalyDetector(), writer=None)
    rollout.reset(trial=3, seed=5)
    segment = rollout.run(controller, max_steps=600, handover=lambda t: t.unexpected)
    segment.steps, segment.transitions, rollout.frames
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from patchdata.anomaly import AnomalyDetector, RobotState, Transition
from patchdata.control import Checkpoint, Command, Controller, Decision
from patchdata.experts.dart import DartNoise
from patchdata.files import jsonable
from patchdata.takes import BufferedSink, TaskCheckpoint
from patchdata.vocabulary import DecisionKind, ReviewOutcome, Verdict

if TYPE_CHECKING:
    from patchdata.planning.plan import Plan
    from patchdata.tasks.base import Observation, Task

HandoverHook = Callable[[Transition], bool]
DART_STREAM = 7
"""Random stream of an episode's DART noise: ``default_rng([seed, DART_STREAM])``."""


class Planner(Protocol):
    """What :func:`patchdata.episode.run_episode` needs of a planner."""

    def plan(self, obs: "Observation") -> "Plan":
        """A plan from the observed state, or raise NoPlanError."""


class EpisodeSink(Protocol):
    """Where an episode is logged (:class:`patchdata.dataset.mcap_episode.EpisodeWriter`)."""

    def write_frame(self, frame) -> None: ...
    def write_phase(self, frame_index: int, phase: str, note: str = "") -> None: ...
    def write_plan(self, frame_index: int, plan: dict) -> None: ...
    def write_transition(self, frame_index: int, waypoint_index: int, phase: str, transition: dict) -> None: ...
    def write_decision(self, frame_index: int, kind: str, details: dict) -> None: ...
    def write_summary(self, frame_index: int, summary: dict) -> None: ...


@dataclass
class SegmentResult:
    """What one :meth:`Rollout.run` did."""

    steps: int = 0
    transitions: list[Transition] = field(default_factory=list)
    handover: Transition | None = None
    """The labelled transition after which the ``handover`` hook stopped the controller."""
    finished: bool = False
    """The controller said it was done (rather than being stopped or running out of steps)."""
    review: str | None = None
    """For a reviewed controller: ``accepted`` or ``discarded`` (None for any other)."""
    redos: int = 0
    """How many takes of a reviewed controller were redone before the last one."""


class _Snapshot:
    """The observation before a step, with lazily rendered images and logged poses."""

    def __init__(self, task: "Task", obs: "Observation") -> None:
        self.task = task
        self.obs = obs
        self.anomaly = False
        self._images: dict[str, np.ndarray] = {}
        self.sim: np.ndarray | None = None
        self.poses: dict | None = None

    def images(self, cameras) -> dict[str, np.ndarray]:
        for camera in cameras:
            if camera not in self._images:
                self._images[camera] = self.task.render(camera)
        return {camera: self._images[camera] for camera in cameras}

    def capture(self) -> None:
        """Record the simulator state and the poses (for logging)."""
        task, obs = self.task, self.obs
        poses = {"eef": (obs.eef_pos, obs.eef_quat)}
        for key, pose in task.true_objects().items():
            poses[f"true/{key}"] = (pose.position, np.array(pose.quat))
        for key, pose in obs.objects.items():
            poses[f"perceived/{key}"] = (pose.position, np.array(pose.quat))
        self.poses = poses
        self.sim = task.simulator_state()


class _Take:
    """One reviewed take: the checkpoint it starts from and the buffer of what it logs."""

    def __init__(self, rollout: "Rollout") -> None:
        self.rollout = rollout
        self.checkpoint = TaskCheckpoint.capture(rollout.task)
        self.snapshot = rollout._require()
        self.frames = rollout.frames
        self.phase = rollout.phase
        self.n_transitions = len(rollout.transitions)
        self.n_forces = len(rollout.forces)
        self.state = rollout._state
        self.last_action = rollout.last_action
        self.sink = rollout.writer
        self._buffer()

    def _buffer(self) -> None:
        self.rollout.writer = BufferedSink() if self.sink is not None else None

    def _rewind(self) -> None:
        r = self.rollout
        self.checkpoint.restore(r.task)
        r._snapshot = self.snapshot
        r.frames = self.frames
        r.phase = self.phase
        del r.transitions[self.n_transitions :]
        del r.forces[self.n_forces :]
        r._state = self.state
        r.last_action = self.last_action

    def redo(self) -> None:
        """Drop what the take logged and start it again from its first state."""
        self._rewind()
        self._buffer()

    def discard(self) -> None:
        """Drop what the take logged and put the task back into its first state."""
        self._rewind()
        self.rollout.writer = self.sink

    def accept(self) -> None:
        """Write what the take logged."""
        buffer = self.rollout.writer
        self.rollout.writer = self.sink
        if isinstance(buffer, BufferedSink):
            buffer.replay(self.sink)


class Rollout:
    """Runs controllers on one task and logs what happens (see the module docstring).

    ``cameras`` are the cameras logged with every frame (all of the task's by default when
    there is a writer); a controller's own :attr:`~patchdata.control.Controller.cameras` are
    rendered for it in any case. ``noise`` is the DART beta applied to the executed actions
    of controllers marked ``noisy``.
    """

    def __init__(
        self,
        task: "Task",
        detector: AnomalyDetector | None = None,
        writer: EpisodeSink | None = None,
        cameras: tuple[str, ...] | None = None,
        noise: float = 0.0,
    ) -> None:
        self.task = task
        self.detector = detector or AnomalyDetector()
        self.writer = writer
        self.cameras = tuple(task.cameras.cameras) if cameras is None and writer is not None else tuple(cameras or ())
        self.noise_beta = float(noise)
        self.frames = 0
        self.phase: str | None = None
        self.transitions: list[Transition] = []
        self.forces: list[float] = []
        """Norm of the external wrist force at every logged step (newtons)."""
        self.planner: Planner | None = None
        """The episode's planner (set by :func:`patchdata.episode.run_episode`; guards and finishers may replan)."""
        self.last_action: np.ndarray | None = None
        """The last executed action (a finisher can continue the gripper command it left)."""
        self._snapshot: _Snapshot | None = None
        self._noise: DartNoise | None = None
        self._state: RobotState | None = None

    # -- episode --------------------------------------------------------------------------
    def reset(self, trial: int, seed: int) -> "Observation":
        """Reset the task to ``(trial, seed)``; the same pair gives the same episode."""
        obs = self.task.reset(trial=trial, seed=seed)
        self.frames = 0
        self.phase = None
        self.transitions = []
        self.forces = []
        self.last_action = None
        self._noise = DartNoise(self.noise_beta, np.random.default_rng([seed, DART_STREAM]))
        self._snapshot = _Snapshot(self.task, obs)
        self._state = RobotState.of(obs)
        return obs

    def resume(self, seed: int = 0) -> "Observation":
        """Start from the task's current state without a reset (the task was reset elsewhere)."""
        obs = self.task.observe()
        self._noise = DartNoise(self.noise_beta, np.random.default_rng([seed, DART_STREAM]))
        self._snapshot = _Snapshot(self.task, obs)
        self._state = RobotState.of(obs)
        return obs

    @property
    def obs(self) -> "Observation":
        """The current observation (the one the next action will be chosen from)."""
        return self._require().obs

    def _require(self) -> _Snapshot:
        if self._snapshot is None:
            raise RuntimeError("reset() must be called before running controllers")
        return self._snapshot

    # -- logging --------------------------------------------------------------------------
    def log_plan(self, plan: "Plan") -> None:
        """Log a plan about to be executed."""
        if self.writer is not None:
            self.writer.write_plan(self.frames, plan.to_dict())

    def log_decision(self, decision: Decision) -> None:
        """Log a decision at the current frame."""
        if self.writer is not None:
            self.writer.write_decision(self.frames, decision.kind, _jsonable(decision.details))

    def _enter_phase(self, phase: str) -> None:
        if phase != self.phase:
            self.phase = phase
            if self.writer is not None:
                self.writer.write_phase(self.frames, phase)

    def _write_frame(self, snap: _Snapshot, command: Command, executed: np.ndarray) -> None:
        from patchdata.dataset.mcap_episode import Frame

        obs = snap.obs
        self.writer.write_frame(
            Frame(
                index=self.frames,
                images=snap.images(self.cameras),
                state=obs.state_vector(),
                eef_pos=obs.eef_pos,
                eef_quat=obs.eef_quat,
                gripper_width=obs.gripper_width,
                contact=obs.contact,
                force=obs.force,
                joint_pos=obs.joint_pos,
                intended=np.asarray(command.action, dtype=np.float32),
                executed=np.asarray(executed, dtype=np.float32),
                phase=command.phase,
                waypoint_index=command.waypoint,
                anomaly=snap.anomaly,
                sim_state=snap.sim,
                poses=snap.poses,
                commanded_pos=obs.commanded_pos,
            )
        )

    # -- the loop -------------------------------------------------------------------------
    def run(self, controller: Controller, max_steps: int | None = None, handover: HandoverHook | None = None) -> SegmentResult:
        """Run ``controller`` from the current state (see the module docstring).

        ``max_steps`` bounds the steps of one take of a reviewed controller.
        """
        snap = self._require()
        task = self.task
        result = SegmentResult()
        take = _Take(self) if getattr(controller, "review", False) else None
        controller.start(task, snap.obs)
        self._state = RobotState.of(snap.obs)
        while max_steps is None or result.steps < max_steps:
            out = controller.act(snap.obs, snap.images(controller.cameras))
            verdict = self._log_decisions(controller, take)
            if verdict == Verdict.REDO:
                take.redo()
                result.redos += 1
                result.steps = 0
                snap = self._snapshot
                controller.start(task, snap.obs)
                continue
            if verdict is not None:
                result.finished = True
                break
            if out is None:
                result.finished = True
                break
            if isinstance(out, Checkpoint):
                transition = self._label(out, snap)
                result.transitions.append(transition)
                if handover is not None and handover(transition):
                    result.handover = transition
                    break
                continue
            executed = controller.execute(out.action, self._noise)
            self._enter_phase(out.phase)
            if self.writer is not None:
                # the frame is the state before the action: its images, poses and simulator
                # state are taken now, not after the step
                snap.capture()
                snap.images(self.cameras)
            obs = task.step(executed)
            self.last_action = np.asarray(executed, dtype=float)
            self.forces.append(float(np.linalg.norm(snap.obs.force)))
            if self.writer is not None:
                self._write_frame(snap, out, executed)
            self.frames += 1
            result.steps += 1
            snap = self._snapshot = _Snapshot(task, obs)
        else:
            verdict = None
        last = self._log_decisions(controller, take)
        verdict = last if last in (Verdict.ACCEPT, Verdict.DISCARD) else verdict
        if take is not None:
            if verdict == Verdict.DISCARD:
                take.discard()
                result.steps = 0
                result.review = ReviewOutcome.DISCARDED
            else:
                take.accept()
                result.review = ReviewOutcome.ACCEPTED
        return result

    def _log_decisions(self, controller: Controller, take: _Take | None) -> str | None:
        """Log the controller's new decisions; return the verdict among them, if any.

        A review decision is logged outside the take's buffer, at the frame the take
        started from (after the take is rewound or written).
        """
        verdict, review = None, None
        for decision in controller.decisions():
            if take is not None and decision.kind == DecisionKind.REVIEW and decision.details.get("verdict") in Verdict:
                verdict, review = decision.details["verdict"], decision
            else:
                self.log_decision(decision)
        if review is not None and take is not None and take.sink is not None:
            take.sink.write_decision(take.frames, review.kind, _jsonable({**review.details, "take_frames": self.frames - take.frames}))
        return verdict

    def _label(self, checkpoint: Checkpoint, snap: _Snapshot) -> Transition:
        wp = checkpoint.waypoint
        observed = RobotState.of(snap.obs)
        expected = RobotState(wp.expected.position, np.array(wp.expected.quat), wp.contact)
        transition = self.detector.label(self._state, expected, observed, action=wp.action, index=wp.index, phase=wp.phase)
        self.transitions.append(transition)
        if transition.unexpected:
            snap.anomaly = True
        if self.writer is not None:
            self.writer.write_transition(self.frames, wp.index, wp.phase, transition.to_dict())
        self._state = observed
        return transition


def _jsonable(value: Any) -> Any:
    """A decision's details as the episode log writes them: floats to 6 digits, NaN kept."""
    return jsonable(value, digits=6, non_finite="keep")
