"""HG-DAgger: a person watches the learned skill act and takes over when it goes wrong.

:class:`TakeoverExpert` wraps a learned controller (the skill) and a person's device and
viewer window (those of :class:`~patchdata.experts.teleop.TeleopExpert`, whose operator steps
it reuses). It runs where the skill would run, and one control step at a time:

* while the **skill** drives, its command is executed as it is (no DART noise) and the frame's
  phase is ``skill``: the learner acted and nobody said what it should have done, so the frame
  carries no label. The window follows in real time so the person can judge it;
* **Shift+T** takes over. From that step the person drives exactly as in a teleoperated
  demonstration: the setpoint first moved to where the hand is, the gripper as the skill left
  it, steps in the view's directions, DART noise scaled to each operator step (at most the
  recorder's ``--noise``), no wind-up in contact. Those frames are ``expert_takeover``
  (:attr:`patchdata.vocabulary.Phase.EXPERT_TAKEOVER`): the intended action is the person's
  (the training label), the executed one the same with the noise;
* **Shift+G** gives control back: the skill goes on from the state the person left. It saw
  every observation meanwhile (its ``observe``, where it has one), so what it remembers of the
  episode -- the touch-down latch of the observation skill -- is what it would be had it driven;
* a take-over lasts at most ``budget_s`` (``+`` extends it); then control goes back by itself;
* **Enter** ends the episode; it also ends when the skill ends (its end observed, or its step
  budget), when the window is closed, or when the viewer's own reset moves the scene.

Each take-over and hand-back is logged as a decision (``takeover``, ``hand_back``) at the frame
it takes effect. What the person sees besides the scene -- the recorder's outcome check, where
the piece is from the slot -- is read from the true state for the person only; the skill reads
its observation alone.

Usage::

    expert = TakeoverExpert(task, skill, "keyboard", TeleopConfig())
    result = rollout.run(expert)      # frames: skill ... expert_takeover ... skill
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from patchdata.control import Checkpoint, Command, Controller, Decision
from patchdata.experts.teleop import Handover, TeleopConfig, TeleopExpert, judge_line, key_table
from patchdata.experts.teleop_keys import TAKEOVER_KEY_HELP, Reading
from patchdata.experts.teleop_viewer import CAMERA_TITLES
from patchdata.tasks.base import grip_yaw
from patchdata.tasks.outcome import Outcome
from patchdata.vocabulary import DecisionKind, Phase, Verdict

if TYPE_CHECKING:
    from patchdata.experts.dart import DartNoise
    from patchdata.experts.teleop_viewer import TeleopViewer
    from patchdata.tasks.base import Observation, Task

SKILL = "skill"
PERSON = "person"
DRIVERS = (SKILL, PERSON)
"""Who drives a step: the learned skill or the person."""
WATCH_MESSAGE = "the learned skill drives: watch it, Shift+T takes over when it goes wrong, Shift+G gives it back"
CLOSED_GRIPPER_M = 0.03
"""A gripper narrower than this holds the piece: the person's gripper starts closed when
taking over before the skill gave any command."""


class TakeoverExpert(TeleopExpert):
    """The learned skill driving, a person taking over and handing back (module docstring)."""

    review = False

    def __init__(
        self,
        task: "Task",
        skill: Controller,
        device: str | Any = "keyboard",
        config: TeleopConfig | None = None,
        viewer: "bool | TeleopViewer" = True,
        out: Callable[[str], None] | None = print,
    ) -> None:
        trial = task.describe_trial(task.trial_index) if task.trial_index is not None else ""
        super().__init__(task, device, config, Handover(reason="takeover", message=WATCH_MESSAGE, trial=trial), viewer, out)
        self.skill = skill
        self.driver = SKILL
        """Who drives now (:data:`DRIVERS`)."""
        self.takeovers = 0
        self.person_frames = 0
        """Frames the person drove (the labelled ones), over the episode."""
        self.skill_frames = 0
        """Frames the skill drove, over the episode."""
        self.ended = ""
        """Why the episode ended here ("" while it runs)."""
        self._request: str | None = None
        self._issuer = SKILL
        """Who gave the command :meth:`execute` is asked about."""
        self._skill_action: np.ndarray | None = None

    @property
    def cameras(self) -> tuple[str, ...]:  # type: ignore[override]
        return tuple(self.skill.cameras)

    @property
    def noisy(self) -> bool:
        """True exactly while the current command is an operator step of the person."""
        return self._issuer == PERSON and self._operator

    # -- the controller protocol ----------------------------------------------------------
    def start(self, task: "Task", obs: "Observation") -> None:
        """Start the skill, open the window and start listening; the skill drives first."""
        self.skill.start(task, obs)
        super().start(task, obs)
        self.driver, self._issuer, self._request = SKILL, SKILL, None
        self.message = WATCH_MESSAGE
        self._refresh()

    def act(self, obs: "Observation", images: dict[str, np.ndarray]) -> Command | Checkpoint | None:
        """The skill's command, or the person's after Shift+T; None once the episode ends.

        The device is read once a step, whoever drives (a person's taps wait until the hand
        has settled after the last one, as in a demonstration)."""
        self._operator = False
        self._floor = None
        self._pace()
        self._watch_window()
        reading = self._read(taps=self.driver == SKILL or self._settled(obs))
        if self._verdict is not None:
            return self._end(self._why)
        if self._request is not None and self._request != self.driver:
            self._switch(self._request, obs, "Shift+G" if self._request == SKILL else "Shift+T")
        self._request = None
        if self.driver == PERSON and self.steps >= self.budget:
            self._switch(SKILL, obs, "the take-over's time was up")
        if self.driver == PERSON:
            return self._person(obs, reading)
        if reading.moving:
            self.message = "the skill drives: Shift+T takes over, then the arrows move the hand"
        out = self.skill.act(obs, images)
        if out is None:
            return self._end("the skill ended")
        if not isinstance(out, Command):  # a skill never checkpoints; pass anything else through
            return out
        self._skill_action = np.asarray(out.action, dtype=float)
        self._issuer = SKILL
        self.skill_frames += 1
        self._refresh()
        return Command(self._skill_action, Phase.SKILL)

    def execute(self, action: np.ndarray, noise: "DartNoise | None") -> np.ndarray:
        """The skill's command as it is; the person's with DART noise on an operator step."""
        if self._issuer == SKILL:
            return np.asarray(action, dtype=float)
        return super().execute(action, noise)

    def decisions(self) -> list[Decision]:
        """The skill's decisions and the take-overs and hand-backs since the last call."""
        return list(self.skill.decisions()) + super().decisions()

    def summary(self) -> dict[str, Any]:
        """Take-overs, the frames each drove, extensions and why it ended, with the skill's summary."""
        return {
            **self.skill.summary(),
            "device": getattr(self.device, "name", type(self.device).__name__),
            "takeovers": self.takeovers,
            "person_frames": self.person_frames,
            "skill_frames": self.skill_frames,
            "extensions": self.extensions,
            "ended": self.ended,
        }

    # -- who drives -----------------------------------------------------------------------
    def _person(self, obs: "Observation", reading: Reading) -> Command:
        """The person's command of this step (the first one moves the setpoint to the hand)."""
        observe = getattr(self.skill, "observe", None)
        if observe is not None:
            observe(obs)
        self._issuer = PERSON
        self.person_frames += 1
        if self._anchor:
            self._anchor = False
            self._refresh()
            return self._command(np.asarray(obs.eef_pos) - self.task.commanded_position())
        command = self._operator_step(obs, reading)
        self._refresh()
        return command

    def _switch(self, driver: str, obs: "Observation", why: str) -> None:
        """Give control to ``driver`` from this step on, and log it."""
        if driver == PERSON:
            self.takeovers += 1
            self._decisions.append(Decision(DecisionKind.TAKEOVER, {"takeover": self.takeovers, "skill_steps": self.skill_frames}))
            self.steps, self._last_tap, self._last_pos = 0, 0, None
            self.budget = round(self.config.budget_s * self.freq)
            last = self._skill_action
            closed = last[7] > 0 if last is not None and last[7] != 0 else float(obs.gripper_width) < CLOSED_GRIPPER_M
            self.gripper = 1.0 if closed else -1.0
            self.yaw = grip_yaw(np.asarray(obs.eef_quat))
            self._anchor = True
            self.message = f"take-over {self.takeovers}: you drive; Shift+G gives it back"
            self._say(f"patchdata: take-over {self.takeovers} after {self.skill_frames} skill steps")
        else:
            self._decisions.append(Decision(DecisionKind.HAND_BACK, {"takeover": self.takeovers, "why": why, "steps": self.steps}))
            self.message = f"the skill drives again ({why})"
            self._say(f"patchdata: take-over {self.takeovers} handed back after {self.steps} steps ({why})")
        self.driver = driver

    def _end(self, why: str) -> None:
        """The episode ends here: say so, stop listening and close the window."""
        self.ended = why
        self._say(f"patchdata: corrections episode ended: {why}; take-overs: {self.takeovers}, your frames: {self.person_frames}")
        self.close()
        return None

    def _do(self, command: str) -> None:
        if command == "takeover":
            self._request = PERSON
            if self.driver == PERSON:
                self.message = "you drive already: Shift+G gives it back"
        elif command == "hand_back":
            self._request = SKILL
            if self.driver == SKILL:
                self.message = "the skill drives already: Shift+T takes over"
        elif command == "accept":
            self._judge(Verdict.ACCEPT, "ended by the operator (Enter)")
        elif command in ("discard", "redo"):
            self.message = "a corrections episode is kept as driven: Enter ends it"
        elif command == "skill":
            self.message = "every frame you drive is a take-over frame: no Shift+M here"
        elif command in ("gripper", "extend") and self.driver == SKILL:
            self.message = "the skill drives: Shift+T takes over first"
        else:
            super()._do(command)

    def _phase(self) -> str:
        return Phase.EXPERT_TAKEOVER

    def _watch_window(self) -> None:
        super()._watch_window()
        if self._verdict == Verdict.REDO:  # the viewer's reset moved the scene: nothing to redo here
            self._why = "the viewer's reset (Backspace) moved the scene"

    # -- what the person sees -------------------------------------------------------------
    def _refresh(self) -> None:
        if self.viewer is not None and self.viewer.window:
            self.viewer.overlay(self.overlay())

    def judge(self) -> Outcome:
        """The recorder's outcome check (shown to the person); its seated advice only while the person drives."""
        if self.driver == PERSON:
            return super().judge()
        self._judged = self.task.outcome()
        return self._judged

    def next_step(self, outcome: Outcome) -> str:
        """What to do next, from who drives and the outcome check."""
        if self.driver == SKILL:
            if outcome.outcome == "success":
                return "the skill has done it: let it finish, or Enter ends the episode"
            return "watch the skill; Shift+T takes over when it goes wrong"
        if outcome.outcome == "success":
            return "open the gripper (Space), lift the hand (Shift+Up), then Shift+G or Enter"
        if not self.inserting:
            return "put it right, then Shift+G gives it back"
        return "lift 3 mm, turn and move it as the Piece line says, lower it; Shift+G gives it back"

    def status(self) -> list[tuple[str, str]]:
        """The status lines: the episode, who drives, the outcome check, next step, time, the hand."""
        outcome = self.judge()
        camera = self.viewer.camera if self.viewer is not None else self.config.camera
        driving = "the learned skill (Shift+T takes over)" if self.driver == SKILL else f"you, take-over {self.takeovers} (Shift+G gives it back)"
        rows = [
            ("Episode", self.handover.trial or "corrections"),
            ("Driving", driving),
            ("Piece" if self.inserting else "Outcome", judge_line(outcome) + (f"; {where}" if (where := self.where()) and outcome.reason != "seated" else "")),
            ("Next", self.next_step(outcome)),
        ]
        if self.driver == PERSON:
            rows.append(("Time left", f"{self._left_s():.0f} s of this take-over, + adds {self.config.extend_s:g} s"))
        rows.append(("Hand", f"gripper {'closed' if self.gripper > 0 else 'open'}, {CAMERA_TITLES[camera]}"))
        return rows

    def keys(self) -> list[tuple[str, str]]:
        """The take-over key table."""
        return key_table(self.config, TAKEOVER_KEY_HELP)

    def instructions(self) -> str:
        """What is printed when the skill starts to act."""
        lines = [
            f"=== patchdata: watch the learned skill{(' - ' + self.handover.trial) if self.handover.trial else ''}",
            "The learned skill drives now. Shift+T takes over when it goes wrong: from then on you drive (your actions are the training labels);",
            "Shift+G gives control back to the skill. Enter ends the episode.",
            f"Time per take-over: {self.config.budget_s:g} s; + adds {self.config.extend_s:g} s; then the skill drives again.",
            f"Device: {getattr(self.device, 'name', 'device')}; keys work in the viewer window (they are read from the whole X session):",
        ]
        lines += [f"  {k:<18} {v}" for k, v in self.keys()]
        return "\n".join(lines)
