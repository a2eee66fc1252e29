"""patchdata's teleoperation keys, and the keyboard device that reads them.

The operator drives the hand in the view they see (:mod:`patchdata.experts.teleop_viewer`
says which way the view looks): the arrows move it in the horizontal plane as it appears on
screen, Shift+Up/Down raise and lower it, Shift+Left/Right turn it about the vertical. One
tap is one step (``--teleop-step``, 10 mm and 5 degrees by default); with Ctrl held a tap
is a fine step (1 mm, 1 degree). Holding a key repeats it (the X server's auto-repeat), at
most one step per control step. Keys take effect in the order they were typed: taps and
commands wait in one queue, and the reader may hold the next tap back until the hand has
stopped (:class:`~patchdata.experts.teleop.TeleopExpert` does), so what a tap does does not
depend on how fast the person types or the machine runs.

Every key MuJoCo's viewer binds is avoided: the viewer toggles a rendering option on every
plain letter (``m`` draws the centres of mass, for instance), on digits 0-5 and Shift+0-5,
on ``, ; ' / \\ ```; it also acts on Tab, Esc, ``[ ]``, Page Up, Backspace (resets the
simulation), F1-F7 and Ctrl+A/C/D/L/M/P/Q (:data:`VIEWER_KEYS`). The arrows, Space and
``= -`` only step or pace the viewer's *own* simulation, which the passive viewer patchdata
opens does not run (:data:`VIEWER_SIMULATION_KEYS`). Commands are therefore Space, Enter,
Delete, ``+`` and Shift+letters, which the viewer leaves alone.

Keys are read with pynput (robosuite's own keyboard dependency) from the whole X session,
like robosuite's ``Keyboard`` device; unlike it, patchdata's device knows held modifiers,
moves relative to the view and never advertises keys it ignores. A scripted operator can
feed the same device object with :meth:`KeyboardDevice.press` and
:meth:`KeyboardDevice.release` (the tests do).

Usage::

    keys = KeyboardDevice()
    keys.start()                       # listen to the X session
    keys.tap("up")                     # or feed events yourself
    reading = keys.read()              # one control step's worth
    reading.move, reading.turn, reading.fine, reading.commands
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

MODIFIERS = ("shift", "ctrl")

COMMANDS = ("gripper", "skill", "camera", "panels", "extend", "accept", "discard", "redo", "takeover", "hand_back")
"""What a command key asks for (besides moving)."""


@dataclass(frozen=True)
class Binding:
    """One key (with the modifiers it needs) and what it does."""

    key: str
    """Key name as :func:`key_name` gives it (``up``, ``space``, ``m``, ``+`` ...)."""
    shift: bool = False
    move: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Step direction in view terms: (right, away from the viewer, up)."""
    turn: float = 0.0
    """Yaw steps, counter-clockwise seen from above."""
    command: str | None = None

    @property
    def label(self) -> str:
        """How the key is written for a person."""
        name = {"up": "Up", "down": "Down", "left": "Left", "right": "Right", "space": "Space", "enter": "Enter", "delete": "Delete"}.get(
            self.key, self.key.upper()
        )
        return f"Shift+{name}" if self.shift else name


BINDINGS = (
    Binding("up", move=(0.0, 1.0, 0.0)),
    Binding("down", move=(0.0, -1.0, 0.0)),
    Binding("left", move=(-1.0, 0.0, 0.0)),
    Binding("right", move=(1.0, 0.0, 0.0)),
    Binding("up", shift=True, move=(0.0, 0.0, 1.0)),
    Binding("down", shift=True, move=(0.0, 0.0, -1.0)),
    Binding("left", shift=True, turn=1.0),
    Binding("right", shift=True, turn=-1.0),
    Binding("space", command="gripper"),
    Binding("m", shift=True, command="skill"),
    Binding("c", shift=True, command="camera"),
    Binding("h", shift=True, command="panels"),
    Binding("+", command="extend"),
    Binding("enter", command="accept"),
    Binding("delete", command="discard"),
    Binding("r", shift=True, command="redo"),
    Binding("t", shift=True, command="takeover"),
    Binding("g", shift=True, command="hand_back"),
)
"""patchdata's keys (the Shift of ``+`` is the keyboard's own: it is matched either way)."""

KEY_HELP = (
    ("Arrows", "move the hand as seen in the view"),
    ("Shift+Up/Down", "raise / lower the hand"),
    ("Shift+Left/Right", "turn the hand"),
    ("hold Ctrl", "fine steps ({fine})"),
    ("Space", "close / open the gripper"),
    ("Shift+M", "the skill starts here"),
    ("Shift+C", "next camera (the goal view comes back as you left it)"),
    ("Shift+H", "hide / show these panels"),
    ("+", "{extend} more time"),
    ("Enter", "done: keep the demonstration"),
    ("Delete", "discard it (twice; plan part kept)"),
    ("Shift+R", "redo from the hand-over (twice)"),
)
"""The key table shown to the operator (``{fine}`` and ``{extend}`` are filled in)."""

TAKEOVER_KEY_HELP = (
    ("Shift+T", "take over from the learned skill"),
    ("Shift+G", "give control back to the skill"),
    ("Arrows", "move the hand as seen in the view (yours only)"),
    ("Shift+Up/Down", "raise / lower the hand"),
    ("Shift+Left/Right", "turn the hand"),
    ("hold Ctrl", "fine steps ({fine})"),
    ("Space", "close / open the gripper"),
    ("Shift+C", "next camera"),
    ("Shift+H", "hide / show these panels"),
    ("+", "{extend} more time for this take-over"),
    ("Enter", "end the episode now"),
)
"""The key table of a person watching the learned skill (``record --mode corrections``,
HG-DAgger, :class:`patchdata.experts.takeover.TakeoverExpert`)."""

VIEWER_KEYS = frozenset(
    {("", c) for c in "ABCDEFGHIJKLMNOPQRSTUVWXYZ"}
    | {("", c) for c in "012345"}
    | {("", c) for c in ",;'/\\`[]"}
    | {("", k) for k in ("tab", "escape", "page_up", "backspace", "f1", "f2", "f3", "f4", "f5", "f6", "f7")}
    | {("shift", c) for c in "012345"}
    | {("shift", "tab")}
    | {("ctrl", c) for c in "ACDLMPQ"}
    | {("alt", c) for c in "CEFGJOPRSV"}
)
"""(modifier, key) pairs MuJoCo 3.3's passive viewer acts on (simulate.cc and the
``mjVISSTRING``/``mjRNDSTRING`` shortcut tables); letters upper case."""

VIEWER_SIMULATION_KEYS = frozenset({("", "space"), ("", "left"), ("", "right"), ("", "-"), ("", "=")})
"""Keys the viewer binds only to its own simulation (play, step, speed), inert in passive mode."""


def viewer_conflicts(bindings=BINDINGS) -> list[Binding]:
    """The bindings that a MuJoCo passive viewer would also act on (there should be none)."""
    out = []
    for b in bindings:
        key = b.key.upper() if len(b.key) == 1 and b.key.isalpha() else b.key
        if (("shift" if b.shift else ""), key) in VIEWER_KEYS:
            out.append(b)
    return out


_PYNPUT_NAMES = {
    "shift_l": "shift",
    "shift_r": "shift",
    "ctrl_l": "ctrl",
    "ctrl_r": "ctrl",
    "page_up": "page_up",
    "page_down": "page_down",
    "backspace": "backspace",
    "esc": "escape",
}
_KEYPAD = {0xFFAB: "+", 0xFF8D: "enter", 0xFF9F: "delete"}
"""X keysyms of the keypad's plus, Enter and Delete."""


def key_name(key) -> str | None:
    """patchdata's name of a pynput key (``Key.up`` -> ``up``, ``KeyCode('M')`` -> ``m``)."""
    name = getattr(key, "name", None)
    if name is not None:
        return _PYNPUT_NAMES.get(name, name)
    char = getattr(key, "char", None)
    if char is not None and len(char) == 1 and char.isprintable():
        return char.lower()
    vk = getattr(key, "vk", None)
    if vk in _KEYPAD:
        return _KEYPAD[vk]
    if vk is not None and 32 < vk < 127:
        return chr(vk).lower()
    return None


@dataclass
class Reading:
    """What the operator asked for in one control step."""

    move: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """Steps in view terms (right, away, up); each in [-1, 1]."""
    turn: float = 0.0
    """Yaw steps (counter-clockwise seen from above), in [-1, 1]."""
    fine: bool = False
    commands: list[str] = field(default_factory=list)
    ignored: list[str] = field(default_factory=list)
    """Keys pressed that patchdata does not use (a plain ``m`` instead of Shift+M, ...)."""

    @property
    def moving(self) -> bool:
        """Whether the operator moves or turns the hand in this step."""
        return bool(np.any(self.move != 0.0) or self.turn != 0.0)


@dataclass(frozen=True)
class _Tap:
    move: tuple[float, float, float]
    turn: float
    fine: bool


class KeyboardDevice:
    """The keyboard as a teleoperation device (see the module docstring).

    Key events may come from any thread (pynput's listener, a test). Taps and commands wait
    in one queue, in the order typed: :meth:`read` gives the commands at its head and then at
    most one tap, so a held key auto-repeating faster than the control rate stops soon after
    it is released (its repeats are capped at :attr:`MAX_PENDING` waiting taps).
    """

    name = "keyboard"
    MAX_PENDING = 4
    """Auto-repeated taps kept waiting; more are dropped."""
    MAX_QUEUED = 64
    """Keys typed one by one kept waiting; more are dropped."""

    def __init__(self, bindings=BINDINGS) -> None:
        self.bindings = tuple(bindings)
        self._lock = threading.Lock()
        self._held: set[str] = set()
        self._down: set[str] = set()
        self._queue: deque[_Tap | str] = deque()
        self._ignored: list[str] = []
        self._listener = None
        self.feeders: list[Callable[["KeyboardDevice"], None]] = []
        """Called at the start of every :meth:`read`: a scripted operator presses keys
        there, as a person would between two control steps."""

    # -- events ---------------------------------------------------------------------------
    def binding(self, key: str, shift: bool) -> Binding | None:
        """The binding of ``key`` with or without Shift (``+`` matches either way)."""
        for b in self.bindings:
            if b.key == key and (b.shift == shift or key == "+"):
                return b
        return None

    def press(self, key: str) -> None:
        """A key went down (auto-repeat presses again)."""
        with self._lock:
            if key in MODIFIERS:
                self._held.add(key)
                return
            repeat = key in self._down
            self._down.add(key)
            b = self.binding(key, "shift" in self._held)
            if b is None:
                if len(key) == 1:
                    self._ignored.append(("Shift+" if "shift" in self._held else "") + key)
                return
            waiting = sum(isinstance(e, _Tap) for e in self._queue)
            if len(self._queue) >= self.MAX_QUEUED or (repeat and b.command is None and waiting >= self.MAX_PENDING):
                return
            self._queue.append(b.command if b.command is not None else _Tap(b.move, b.turn, "ctrl" in self._held))

    def release(self, key: str) -> None:
        """A key went up."""
        with self._lock:
            self._held.discard(key)
            self._down.discard(key)

    def command(self, name: str) -> None:
        """Ask for a command (one of :data:`COMMANDS`) as its key would (another device's button)."""
        if name not in COMMANDS:
            raise ValueError(f"unknown command {name!r}; one of {', '.join(COMMANDS)}")
        with self._lock:
            self._queue.append(name)

    def tap(self, key: str, shift: bool = False, ctrl: bool = False) -> None:
        """Press and release ``key`` with the given modifiers held."""
        mods = [m for m, on in (("shift", shift), ("ctrl", ctrl)) if on]
        for m in mods:
            self.press(m)
        self.press(key)
        self.release(key)
        for m in reversed(mods):
            self.release(m)

    def held(self, modifier: str) -> bool:
        """Whether a modifier (``shift``, ``ctrl``) is held now."""
        with self._lock:
            return modifier in self._held

    # -- reading --------------------------------------------------------------------------
    def read(self, taps: bool = True) -> Reading:
        """One control step's worth: the commands at the head of the queue, then the next tap
        (unless ``taps`` is False: it waits, and so does everything typed after it)."""
        for feed in list(self.feeders):
            feed(self)
        with self._lock:
            reading = Reading(ignored=self._ignored, fine="ctrl" in self._held)
            self._ignored = []
            while self._queue and isinstance(self._queue[0], str):
                reading.commands.append(self._queue.popleft())
            if taps and self._queue:
                tap = self._queue.popleft()
                reading.move = np.array(tap.move, dtype=float)
                reading.turn = tap.turn
                reading.fine = tap.fine
        return reading

    def clear(self) -> None:
        """Forget pending taps and commands (a new take starts)."""
        with self._lock:
            self._queue.clear()
            self._ignored = []

    @property
    def pending(self) -> int:
        """Taps and commands typed and not yet read."""
        with self._lock:
            return len(self._queue)

    @property
    def live(self) -> bool:
        """Whether anything can still press keys (a listener or a feeder)."""
        return self._listener is not None or bool(self.feeders)

    # -- the X session --------------------------------------------------------------------
    def start(self) -> None:
        """Listen to the X session's keyboard (pynput), until :meth:`stop`."""
        if self._listener is not None:
            return
        from pynput.keyboard import Listener

        def on_press(key) -> None:
            name = key_name(key)
            if name is not None:
                self.press(name)

        def on_release(key) -> None:
            name = key_name(key)
            if name is not None:
                self.release(name)

        self._listener = Listener(on_press=on_press, on_release=on_release)
        self._listener.start()

    def stop(self) -> None:
        """Stop listening."""
        if self._listener is not None:
            self._listener.stop()
            self._listener = None
