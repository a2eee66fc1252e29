"""Human demonstrations: a person at the keyboard or a SpaceMouse, watching MuJoCo's viewer.

:class:`TeleopExpert` is a reviewed controller (:mod:`patchdata.rollout`): it takes over
where the plan stopped and continues the robot's state -- the gripper as the plan left it,
the setpoint moved to where the hand is -- then turns the person's input into ordinary task
actions (translation relative to the view, a downward orientation turned about the vertical,
the gripper command). Each input that moves the hand is one operator action, and only those
get DART noise (:attr:`TeleopExpert.noisy`): an idle hand stays where it is. The noise is
scaled to the operator's step (:attr:`TeleopConfig.noise_fraction`), so a 1 mm fine step stays
a 1 mm step; and while the hand is in contact the commanded position never goes more than
:attr:`TeleopConfig.press_depth_m` below it, so pressing down does not wind up the setpoint
(one tap up lifts the hand again).

At the hand-over it prints, and draws in the viewer window, what a person needs: the keys
(:mod:`patchdata.experts.teleop_keys`), why the plan was stopped (:class:`Handover`, filled in
by the recorder), the phase (``reset`` until Shift+M marks the start of the skill, then
``skill``), what to do next (for an insertion: lift, align by the outcome line, lower), the recorder's
own outcome check of the piece, live (in the slot, partly, not; tilt, offset: the person's
eyes, shown to the person only, never to a learned controller), and the time left, which
``+`` extends. Shift+H hides the panels. When the time is up the robot holds and waits. The person ends the take: Enter keeps the demonstration, Delete (twice) discards it,
Shift+R (twice) starts it again from the hand-over state; the rollout loop buffers the take
and writes it only when it is kept. Closing the window discards it; the viewer's own reset
(Backspace) restarts the take from the hand-over.

Needs a display (and, for the SpaceMouse, the ``hidapi`` package and the device);
:func:`check_device` says plainly what is missing. Without a window (``viewer=False``) and
with a device object fed by a script, the same controller runs headless (the tests).

Usage::

    expert = TeleopExpert(task, "keyboard", TeleopConfig(step_m=0.005), Handover.after(FinishReason.PLAN_DONE, task))
    result = rollout.run(expert)          # result.review: "accepted" or "discarded"
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from patchdata.config import DictConfig
from patchdata.control import Command, Controller, Decision
from patchdata.experts.dart import DartNoise
from patchdata.experts.teleop_keys import BINDINGS, KEY_HELP, KeyboardDevice, Reading
from patchdata.experts.teleop_viewer import CAMERA_TITLES, CAMERAS, TeleopViewer
from patchdata.tasks.outcome import Outcome
from patchdata.tasks.base import down_quat, grip_yaw
from patchdata.vocabulary import DecisionKind, FinishReason, Verdict

if TYPE_CHECKING:
    from patchdata.anomaly import Transition
    from patchdata.tasks.base import Observation, Task

DEVICES = ("keyboard", "spacemouse")
CONFIRM_READS = 60
"""A second Delete or Shift+R must come within this many device reads (3 s at 20 Hz)."""
SETTLE_MIN_STEPS = 12
"""A key tap waits at least this many control steps after the last one (0.6 s at 20 Hz) ..."""
SETTLED_M_S = 0.002
"""... and until the hand moves slower than this (metres per second) ..."""
SETTLE_MAX_STEPS = 24
"""... or this many control steps have passed since the last tap (1.2 s at 20 Hz)."""


@dataclass(frozen=True)
class TeleopConfig(DictConfig):
    """How a person's input becomes actions (``patchdata record --teleop-*``)."""

    step_m: float = 0.01
    """Translation of one tap (or of a full SpaceMouse deflection for one control step)."""
    fine_step_m: float = 0.001
    """The same with Ctrl held."""
    turn_deg: float = 5.0
    fine_turn_deg: float = 1.0
    budget_s: float = 120.0
    """Time for one demonstration; ``+`` adds ``extend_s``."""
    extend_s: float = 30.0
    camera: str = "goal"
    """First camera of the window: goal, wrist, overhead or angled."""
    realtime: bool = True
    """With a window, never run faster than the control rate."""
    noise_fraction: float = 0.5
    """DART noise of an operator's step as a fraction of the step: the executed step gets
    uniform noise in [-f s, f s] on each axis (s the step's length), never more than the
    recorder's ``--noise``. The paper's rule for beta is "high enough to make the skill
    reliable, but not so high that the human cannot complete the task": 0.5 keeps the
    authors' 5 mm on a 10 mm step and gives a 1 mm fine step 0.5 mm, which can never turn a
    step back. A large fraction (10) gives every step the whole ``--noise``, as before."""
    press_depth_m: float = 0.003
    """While the hand is in contact, how far below it the commanded position may go (the
    scripted expert presses this deep): pressing down never winds up the setpoint."""

    def __post_init__(self) -> None:
        if not 0.0 < self.step_m <= 0.03:
            raise ValueError(f"teleop step must be in (0, 0.03] metres, got {self.step_m}")
        if not 0.0 < self.fine_step_m <= self.step_m:
            raise ValueError(f"teleop fine step must be in (0, step] = (0, {self.step_m}] metres, got {self.fine_step_m}")
        if not (0.0 < self.turn_deg <= 45.0 and 0.0 < self.fine_turn_deg <= self.turn_deg):
            raise ValueError(f"teleop turns must satisfy 0 < fine ({self.fine_turn_deg}) <= coarse ({self.turn_deg}) <= 45 degrees")
        if self.budget_s <= 0 or self.extend_s <= 0:
            raise ValueError(f"teleop time and extension must be positive seconds, got {self.budget_s} and {self.extend_s}")
        if self.camera not in CAMERAS:
            raise ValueError(f"teleop camera must be one of {', '.join(CAMERAS)}, got {self.camera!r}")
        if not 0.0 <= self.noise_fraction <= 10.0:
            raise ValueError(f"teleop noise fraction must be in [0, 10] (of the step), got {self.noise_fraction}")
        if not 0.0 < self.press_depth_m <= 0.02:
            raise ValueError(f"teleop press depth must be in (0, 0.02] metres, got {self.press_depth_m}")


def explain_transition(t: "Transition") -> str:
    """One line a person understands for why a labelled transition was unexpected."""
    parts = []
    for test in t.reason.split("+"):
        if test == "position":
            parts.append(f"the hand ended {t.error_pos_m * 1000:.0f} mm from where the plan expected (allowed {t.bound_z * t.sigma_pos_m * 1000:.0f} mm)")
        elif test == "rotation":
            parts.append("the hand turned more than the plan expected")
        elif test == "unexpected_contact":
            parts.append("the robot touched something the plan did not expect")
        elif test == "missing_contact":
            parts.append("a contact the plan expected did not happen")
        elif test != "ok":
            parts.append(test)
    return f"plan step {t.index} ({t.phase}): " + "; ".join(parts or ["unexpected"])


@dataclass(frozen=True)
class Handover:
    """Why the person takes over, and the gripper command the robot was given last."""

    reason: str = FinishReason.HANDOVER
    """The recorder's finisher reason (:class:`~patchdata.vocabulary.FinishReason`): handover, no_plan, plan_done or no_planner."""
    message: str = ""
    """One line saying why, for a person."""
    gripper: float = -1.0
    """The last gripper command (-1 open, +1 closed); the demonstration continues it."""
    trial: str = ""

    @classmethod
    def after(
        cls, reason: str, task: "Task", transition: "Transition | None" = None, last_action: np.ndarray | None = None, no_plan: dict | None = None
    ) -> "Handover":
        """The hand-over of an episode: ``reason`` and what the rollout knows about it."""
        if reason == FinishReason.HANDOVER and transition is not None:
            message = explain_transition(transition)
        elif reason == FinishReason.NO_PLAN:
            why = f" ({no_plan['reason']})" if no_plan and no_plan.get("reason") else ""
            message = f"the planner found no plan{why}: do the whole task"
        elif reason == FinishReason.PLAN_DONE:
            message = "full demonstration: the plan grasped the piece; carry it and finish the task"
        elif reason == FinishReason.NO_PLANNER:
            message = "this task has no planner: do the whole task"
        else:
            message = reason
        gripper = float(np.sign(last_action[7])) if last_action is not None and last_action[7] != 0 else -1.0
        trial = task.describe_trial(task.trial_index) if task.trial_index is not None else ""
        return cls(reason=reason, message=message, gripper=gripper, trial=trial)


def check_device(device: str) -> str | None:
    """None if ``device`` can be used here, else one line saying what is missing."""
    if device not in DEVICES:
        return f"unknown teleoperation device {device!r}; use keyboard or spacemouse"
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return f"the {device} expert needs a display to show the scene (DISPLAY is not set); record on a machine with a desktop, or use --expert scripted"
    if device == "spacemouse":
        try:
            import hid  # noqa: F401
        except ImportError:
            return "the spacemouse expert needs the hidapi package (pip install hidapi) and a connected 3Dconnexion SpaceMouse"
    return None


def open_device(device: str):
    """The input device called ``device`` (keyboard or spacemouse), not yet listening."""
    if device == "keyboard":
        return KeyboardDevice()
    if device == "spacemouse":
        from patchdata.experts.teleop_spacemouse import SpaceMouseDevice

        return SpaceMouseDevice()
    raise ValueError(f"unknown teleoperation device {device!r}; use keyboard or spacemouse")


def key_table(config: TeleopConfig, table: tuple[tuple[str, str], ...] = KEY_HELP) -> list[tuple[str, str]]:
    """The keys of ``table`` and what they do, with this configuration's step sizes filled in."""
    fine = f"{config.fine_step_m * 1000:g} mm, {config.fine_turn_deg:g} deg"
    extend = f"{config.extend_s:g} s"
    return [(k, v.format(fine=fine, extend=extend)) for k, v in table]


INSERTION_METHOD = (
    ("How to insert", "Shift+M, lift it 3 mm (Ctrl+Shift+Up), turn and move it as"),
    ("", "the Piece line says (Ctrl: 1 deg, 1 mm), lower it: it drops in"),
)
"""The on-screen method for a ``slot/...`` target: lift the piece just clear of the board,
square it and bring it over the hole by what the live outcome line reports (in the goal
view's own directions: the view is square to the slot at a patch hand-over, so each arrow
moves along one of its edges), and lower it; the 2 mm clearance a side takes a fine step's
noise. The paper's press-and-slide (what the scripted expert does) stays in the docs as a
fallback: typed blind it seated 1 of 7 patch hand-overs, the method above 7 of 7
(benchmarks/teleop_guide.py, docs/recording.md)."""


def judge_line(outcome: Outcome) -> str:
    """The recorder's outcome check, in words a person reads at a glance."""
    d = outcome.details
    if "fraction_in_slot" not in d:
        extra = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in d.items())
        return f"{outcome.outcome}: {outcome.reason.replace('_', ' ')}" + (f" ({extra})" if extra else "")
    how = f"tilt {d['tilt_deg']:.0f} deg, offset {d['offset_from_slot_m'] * 1000:.0f} mm"
    if outcome.reason == "seated":
        return f"SEATED: in the slot ({how})"
    if outcome.outcome == "partial":
        edge = ", tilted on the edge" if outcome.reason == "tilted_on_edge" else ""
        return f"partly in the slot: {d['fraction_in_slot']:.0%}{edge} ({how})"
    where = "hit the obstacle" if outcome.reason == "hit_obstacle" else "not in the slot"
    return f"{where} ({how})"


def where_line(offset: np.ndarray, right: np.ndarray, away: np.ndarray, turn_deg: float | None) -> str:
    """Where the piece is from its slot, in the view's terms: ``3 mm right, 1 mm towards
    you, turned 9 deg counter-clockwise`` (``offset`` the piece's centre less the slot's,
    metres; ``right``/``away`` the view's horizontal axes; ``turn_deg`` the piece's turn
    from the slot's, counter-clockwise seen from above, None for a round piece)."""
    r, a = float(np.asarray(offset) @ right) * 1000, float(np.asarray(offset) @ away) * 1000
    parts = [
        f"{abs(r):.0f} mm {'right' if r > 0 else 'left'}" if round(abs(r)) else "",
        f"{abs(a):.0f} mm {'away from you' if a > 0 else 'towards you'}" if round(abs(a)) else "",
    ]
    if turn_deg is not None and round(abs(turn_deg)):
        parts.append(f"turned {abs(turn_deg):.0f} deg {'counter-clockwise' if turn_deg > 0 else 'clockwise'}")
    return ", ".join(p for p in parts if p) or "right over the slot"


class TeleopExpert(Controller):
    """A person finishing the task through a device and the viewer (module docstring)."""

    review = True
    cameras: tuple[str, ...] = ()

    def __init__(
        self,
        task: "Task",
        device: str | Any = "keyboard",
        config: TeleopConfig | None = None,
        handover: Handover | None = None,
        viewer: bool | TeleopViewer = True,
        out: Callable[[str], None] | None = print,
    ) -> None:
        self.task = task
        self.config = config or TeleopConfig()
        self.handover = handover or Handover()
        if isinstance(device, str):
            if viewer is True:
                problem = check_device(device)
                if problem:
                    raise RuntimeError(problem)
            device = open_device(device)
        self.device = device
        self._viewer_arg = viewer
        self.viewer: TeleopViewer | None = viewer if isinstance(viewer, TeleopViewer) else None
        self.out = out
        self.freq = int(task.config.control_freq)
        self.take = 0
        self.extensions = 0
        self.steps = 0
        """Steps of the current take."""
        self.budget = 0
        """Steps the current take may run before the robot holds and waits."""
        self.gripper = self.handover.gripper
        self.yaw = 0.0
        self.segment = "reset"
        self.message = ""
        self._operator = False
        self._beta = 0.0
        """The DART bound of the current operator step (metres)."""
        self._floor: float | None = None
        """Lowest commanded height allowed now (in contact: the hand's height less the press depth)."""
        self._judged: Outcome | None = None
        self._last_tap = 0
        self._last_pos: np.ndarray | None = None
        self._anchor = True
        self._verdict: Verdict | None = None
        self._why = ""
        self._confirm: dict[str, int] = {}
        self._reads = 0
        self._decisions: list[Decision] = []
        self._last_time = 0.0
        self._next_tick = 0.0

    # -- the controller protocol ----------------------------------------------------------
    @property
    def noisy(self) -> bool:
        """True exactly while the current command is one the operator gave (DART noise)."""
        return self._operator

    def start(self, task: "Task", obs: "Observation") -> None:
        """Begin a take from the current state (the hand-over, or again after a redo)."""
        self.take += 1
        if self.take == 1:
            if self.viewer is None:
                self.viewer = TeleopViewer(task, self.config.camera, window=self._viewer_arg is True, objects=obs.objects)
            if hasattr(self.device, "start") and self.viewer.window:
                self.device.start()
            self._print_instructions()
        self.device.clear()
        self.steps = 0
        self.budget = round(self.config.budget_s * self.freq)
        self.gripper = 1.0 if self.handover.gripper > 0 else -1.0
        self.yaw = grip_yaw(np.asarray(obs.eef_quat))
        self.segment = "reset"
        self._anchor = True
        self._floor = None
        self._judged = None
        self._last_tap, self._last_pos = 0, None
        self._verdict = None
        self._confirm = {}
        if self.take > 1:
            self.message = f"take {self.take} of demonstration 1: again from the hand-over"
        self._last_time = float(task.sim.data.time)
        self._refresh()

    def act(self, obs: "Observation", images: dict[str, np.ndarray]) -> Command | None:
        """The next action from the person's input, or None once the take is judged."""
        self._operator = False
        self._floor = None
        if self._anchor:
            self._anchor = False
            return self._command(np.asarray(obs.eef_pos) - self.task.commanded_position())
        self._pace()
        self._watch_window()
        if self._verdict is None:
            reading = self._read(taps=self._settled(obs))
            self._refresh()
            if self._verdict is None and self.steps >= self.budget:
                self._wait_for_verdict()
        if self._verdict is not None:
            return self._finish()
        return self._operator_step(obs, reading)

    def _operator_step(self, obs: "Observation", reading: Reading) -> Command:
        """The command of one control step from what the operator asked for in ``reading``:
        the step in the view's directions, the turn, the floor in contact, the step's DART bound."""
        step = self.config.fine_step_m if reading.fine else self.config.step_m
        turn = self.config.fine_turn_deg if reading.fine else self.config.turn_deg
        right, away = self.viewer.axes()
        move = step * (reading.move[0] * right + reading.move[1] * away + reading.move[2] * np.array([0.0, 0.0, 1.0]))
        self.yaw += math.radians(turn) * reading.turn
        if reading.moving:
            self._last_tap = self.steps
        self._operator = bool(np.any(move != 0.0))
        self._floor = float(obs.eef_pos[2]) - self.config.press_depth_m if obs.contact else None
        move = self._above_floor(move)
        self._beta = self.config.noise_fraction * float(np.linalg.norm(move))  # of the step taken: a press stopped at the floor is a short step
        self.steps += 1
        return self._command(move)

    def execute(self, action: np.ndarray, noise: DartNoise | None) -> np.ndarray:
        """The executed action: an operator step with DART noise scaled to the step (at most
        the episode's beta), and never more than the press depth below the hand in contact."""
        if self._operator and noise is not None:
            executed = noise.apply(action, beta=min(noise.beta, self._beta))
        else:
            executed = np.array(action, dtype=float)
        executed[:3] = self._above_floor(executed[:3])
        return executed

    def _above_floor(self, move: np.ndarray) -> np.ndarray:
        """``move`` raised where it would take the commanded position below the floor (a
        setpoint already below it comes back up to it)."""
        move = np.array(move, dtype=float)
        if self._floor is not None:
            z = float(self.task.commanded_position()[2])
            move[2] = max(move[2], self._floor - z)
        return move

    def decisions(self) -> list[Decision]:
        """The take's verdict, once given."""
        out, self._decisions = self._decisions, []
        return out

    def summary(self) -> dict[str, Any]:
        """Device, takes, time used and extensions (the episode's ``controller_summary``)."""
        return {
            "device": getattr(self.device, "name", type(self.device).__name__),
            "takes": self.take,
            "steps": self.steps,
            "budget_steps": self.budget,
            "extensions": self.extensions,
            "camera": self.viewer.camera if self.viewer else self.config.camera,
        }

    # -- input ----------------------------------------------------------------------------
    def _command(self, move: np.ndarray) -> Command:
        action = np.concatenate([move, down_quat(self.yaw), [self.gripper]])
        return Command(action, self._phase())

    def _phase(self) -> str:
        """The phase of the operator's commands: ``expert_reset`` until Shift+M, then ``expert_skill``."""
        return f"expert_{self.segment}"

    def _settled(self, obs: "Observation") -> bool:
        """Whether the next key tap may go now: the hand has had time to stop since the last
        one, so a tap does the same however fast the taps came (a held key repeats at most
        1.7 times a second)."""
        pos = np.asarray(obs.eef_pos, dtype=float)
        speed = 0.0 if self._last_pos is None else float(np.linalg.norm(pos - self._last_pos)) * self.freq
        self._last_pos = pos
        since = self.steps - self._last_tap
        return since >= SETTLE_MIN_STEPS and (speed < SETTLED_M_S or since >= SETTLE_MAX_STEPS)

    def _read(self, taps: bool = True) -> Reading:
        self._reads += 1
        reading = self.device.read(taps)
        for key in reading.ignored:
            letter = key[-1:].lower()
            shifted = next((b for b in BINDINGS if b.key == letter and b.shift), None)
            self.message = f"{key} is the viewer's, not patchdata's" + (f": use {shifted.label}" if shifted else "")
        for command in reading.commands:
            self._do(command)
        return reading

    def _do(self, command: str) -> None:
        if command == "gripper":
            self.gripper = -self.gripper
            self.message = "gripper closing" if self.gripper > 0 else "gripper opening"
        elif command == "skill":
            if self.segment == "reset":
                self.segment = "skill"
                self.message = "the skill starts here"
            else:
                self.message = "the skill start is already marked"
        elif command == "camera" and self.viewer is not None:
            self.message = f"camera: {CAMERA_TITLES[self.viewer.next_camera()]}"
        elif command == "panels" and self.viewer is not None:
            self.message = "panels shown (Shift+H hides them)" if self.viewer.toggle_panels() else ""
        elif command == "extend":
            self.budget += round(self.config.extend_s * self.freq)
            self.extensions += 1
            self.message = f"{self.config.extend_s:g} s more: {self._left_s():.0f} s left"
        elif command == "accept":
            if self.segment == "reset" and not self._confirmed("accept"):
                self.message = "no skill start marked (Shift+M): Enter again keeps it as it is"
            else:
                self._judge(Verdict.ACCEPT, "kept by the operator")
        elif command == "discard":
            if self._confirmed("discard"):
                self._judge(Verdict.DISCARD, "discarded by the operator")
            else:
                self.message = "Delete again discards this demonstration (the plan part is kept)"
        elif command == "redo":
            if self._confirmed("redo"):
                self._judge(Verdict.REDO, "redone by the operator")
            else:
                self.message = "Shift+R again starts this demonstration again from the hand-over"
        elif command in ("takeover", "hand_back"):
            self.message = "Shift+T and Shift+G take over from and give back to a learned skill (record --mode corrections)"

    def _confirmed(self, what: str) -> bool:
        asked = self._confirm.get(what)
        if asked is not None and self._reads - asked <= CONFIRM_READS:
            return True
        self._confirm[what] = self._reads
        return False

    def _judge(self, verdict: Verdict, why: str) -> None:
        self._verdict, self._why = verdict, why

    def _watch_window(self) -> None:
        if self.viewer is not None and not self.viewer.is_running():
            self._judge(Verdict.DISCARD, "the viewer window was closed")
        elif float(self.task.sim.data.time) + 1e-9 < self._last_time:
            self._judge(Verdict.REDO, "the viewer's reset (Backspace) moved the scene")
        self._last_time = float(self.task.sim.data.time)

    def _wait_for_verdict(self) -> None:
        """Time is up: hold (no steps, no frames) until a verdict or more time."""
        self.message = "time is up: Enter keeps it, Delete discards, Shift+R redoes, + gives more time"
        while self._verdict is None and self.steps >= self.budget:
            if not self.device.live and (self.viewer is None or not self.viewer.window):
                self._judge(Verdict.ACCEPT, "time is up and nobody is there to ask")
                break
            self._refresh()
            if self.viewer is not None and self.viewer.window:
                self.viewer.sync()
                time.sleep(1.0 / self.freq)
            self._watch_window()
            self._read()

    def _finish(self) -> None:
        verdict = self._verdict
        self._decisions.append(
            Decision(DecisionKind.REVIEW, {"verdict": verdict, "take": self.take, "steps": self.steps, "why": self._why, "segment": self.segment})
        )
        words = {Verdict.ACCEPT: "kept", Verdict.DISCARD: "discarded", Verdict.REDO: "to be redone from the hand-over"}
        self.message = f"{self._take_name()} {words[verdict]}"
        self._say(f"patchdata: {self._take_name()} {words[verdict]} ({self._why}; {self.steps} steps)")
        self._refresh()
        if verdict != Verdict.REDO:
            self.close()
        return None

    def close(self) -> None:
        """Stop listening and close the window."""
        if hasattr(self.device, "stop"):
            self.device.stop()
        if self.viewer is not None:
            self.viewer.close()

    # -- what the person sees -------------------------------------------------------------
    def _pace(self) -> None:
        if self.viewer is None or not self.viewer.window:
            return
        self.viewer.sync()
        if self.config.realtime:
            now = time.monotonic()
            if self._next_tick > now:
                time.sleep(self._next_tick - now)
            self._next_tick = max(now, self._next_tick) + 1.0 / self.freq

    def _left_s(self) -> float:
        return max(self.budget - self.steps, 0) / self.freq

    def _take_name(self) -> str:
        """``demonstration 1``, or ``take 2 of demonstration 1`` after a redo."""
        return f"take {self.take} of demonstration 1" if self.take > 1 else "demonstration 1"

    @property
    def inserting(self) -> bool:
        """Whether the goal is a slot (the press-and-slide method applies)."""
        return self.task.target_key().startswith("slot/")

    def judge(self) -> Outcome:
        """The recorder's own outcome check of the current state (shown to the person)."""
        outcome = self.task.outcome()
        if self._judged is not None and (outcome.reason == "seated") != (self._judged.reason == "seated"):
            self.message = "seated: open the gripper (Space), lift the hand (Shift+Up), Enter" if outcome.reason == "seated" else "no longer seated"
        self._judged = outcome
        return outcome

    def where(self) -> str | None:
        """Where the piece is from its slot, in the view's terms (:func:`where_line`), from
        the true state the outcome check judges; None unless the goal is a slot."""
        held = self.task.held_object() if self.inserting else None
        if held is None or self.viewer is None:
            return None
        objects = self.task.true_objects()
        piece, slot = objects.get(held[0]), objects.get(self.task.target_key())
        if piece is None or slot is None:
            return None
        offset = piece.position - slot.position
        offset[2] = 0.0
        period = held[1]
        turn = None
        if period > 0:
            turn = math.degrees((piece.yaw - slot.yaw + period / 2) % period - period / 2)
        return where_line(offset, *self.viewer.axes(), turn)

    def next_step(self, outcome: Outcome) -> str:
        """What to do next, from the phase and the outcome check."""
        if outcome.outcome == "success":
            return "open the gripper (Space), lift the hand (Shift+Up), then Enter" if self.gripper > 0 else "lift the hand (Shift+Up), then Enter"
        if not self.inserting:
            return {"reset": "get to where the skill starts, then Shift+M", "skill": "do it, then Enter"}[self.segment]
        if self.segment == "reset":
            return "Shift+M where the skill starts: the piece beside the slot"
        if outcome.outcome == "partial":
            if outcome.reason == "tilted_on_edge":
                return "tilted: lift 3 mm, align as the Piece line says, lower it"
            return "press it home (Ctrl+Shift+Down)"
        return "lift 3 mm, turn and move it as the Piece line says, lower it"

    def status(self) -> list[tuple[str, str]]:
        """The status lines: take, why, phase, the outcome check, next step, time, and the
        step size, gripper and camera."""
        outcome = self.judge()
        phase = {"reset": "reset: Shift+M marks where the skill starts", "skill": "skill: from the Shift+M on"}[self.segment]
        fine = self.device.held("ctrl") if hasattr(self.device, "held") else False
        step = f"{(self.config.fine_step_m if fine else self.config.step_m) * 1000:g} mm" + (" (fine)" if fine else "")
        camera = self.viewer.camera if self.viewer is not None else self.config.camera
        take = "1" if self.take <= 1 else f"take {self.take} of demonstration 1"
        return [
            ("Demonstration", take + (f" - {self.handover.trial}" if self.handover.trial else "")),
            ("Why", self.handover.message),
            ("Phase", phase),
            ("Piece" if self.inserting else "Outcome", judge_line(outcome) + (f"; {where}" if (where := self.where()) and outcome.reason != "seated" else "")),
            ("Next", self.next_step(outcome)),
            ("Time left", f"{self._left_s():.0f} s ({max(self.budget - self.steps, 0)} steps), + adds {self.config.extend_s:g} s"),
            ("Hand", f"step {step}, gripper {'closed' if self.gripper > 0 else 'open'}, {CAMERA_TITLES[camera]}"),
        ]

    def keys(self) -> list[tuple[str, str]]:
        """The key table the viewer shows (with the insertion method for a slot)."""
        return key_table(self.config) + (list(INSERTION_METHOD) if self.inserting else [])

    def overlay(self) -> list[tuple[str, str, str]]:
        """The viewer's text boxes: (corner, left column, right column)."""
        keys = self.keys()
        status = self.status()
        titles, values = [], []
        for title, value in status:
            lines = _wrap(value)
            titles += [title] + [""] * (len(lines) - 1)
            values += lines
        boxes = [
            ("top left", "patchdata keys\n" + "\n".join(k for k, _ in keys), "\n" + "\n".join(v for _, v in keys)),
            ("bottom left", "\n".join(titles), "\n".join(values)),
        ]
        if self.message:
            boxes.append(("top right", self.message, ""))
        return boxes

    def _refresh(self) -> None:
        if self.viewer is not None:
            self.viewer.overlay(self.overlay())

    def instructions(self) -> str:
        """What is printed at the hand-over."""
        lines = [
            f"=== patchdata: your turn{(' - ' + self.handover.trial) if self.handover.trial else ''}",
            f"Why: {self.handover.message}",
            "Phase: reset until Shift+M marks where the skill starts, then skill; Enter when done.",
            *(["How to insert: " + " ".join(v for _, v in INSERTION_METHOD)] if self.inserting else []),
            "The window shows the goal view (a side view in the bottom-right corner) and, live, whether the piece is in the slot; Shift+H hides the panels.",
            f"Time: {self.config.budget_s:g} s ({round(self.config.budget_s * self.freq)} steps at {self.freq} Hz); + adds {self.config.extend_s:g} s.",
            f"Device: {getattr(self.device, 'name', 'device')}; keys work in the viewer window (they are read from the whole X session):",
        ]
        lines += [f"  {k:<18} {v}" for k, v in key_table(self.config)]
        return "\n".join(lines)

    def _print_instructions(self) -> None:
        self._say("\n" + self.instructions())  # below a progress bar's line

    def _say(self, text: str) -> None:
        if self.out is not None:
            self.out(text)


def _wrap(text: str, width: int = 60) -> list[str]:
    """A long status value as lines of at most ``width`` characters (two at most)."""
    words, lines, line = text.split(), [], ""
    for word in words:
        if line and len(line) + 1 + len(word) > width:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}".strip()
    lines.append(line)
    return lines[:2]
