"""Does the on-screen guide seat the piece when typed blind, and how far does it depend on luck?

At each patch hand-over (the recorder's own Algorithm 1 episode, headless, DART beta 5 mm) a
scripted person reads the panel's Piece line once -- what the screen shows: the recorder's
outcome check of the piece, in the goal view's directions -- and types one fixed key sequence
written from it, never looking again:

- ``lift-align-lower`` (the guide since issue 21): Shift+M, lift 3 mm (Ctrl+Shift+Up x3),
  turn by the degrees shown (Ctrl+Shift+Left/Right, 1 deg a tap), move by the millimetres
  shown (Ctrl+arrows, 1 mm a tap), lower it (Ctrl+Shift+Down x6), Space, Shift+Up, Enter;
- ``press-and-slide`` (the guide before): Shift+M, six times Ctrl+Shift+Down and one fine step
  towards the slot along the view's left-right (the side the Piece line names), three
  Ctrl+Shift+Down, Space, Shift+Up, Enter.

The keys are queued at once (each tap waits for the hand to stop, as in the recorder) or one
every ``--every`` control steps (a slower typist). Prints one line per hand-over and the
seated count per method.

Usage::

    uv run python benchmarks/teleop_guide.py                      # trials 1, 3, 5 (the Xvfb test's)
    uv run python benchmarks/teleop_guide.py --trials 0-6 --seeds 0,1 --every 20
"""

from __future__ import annotations

import argparse
import re

from patchdata._runtime import prepare

prepare()

from patchdata.experts.teleop import TeleopConfig, TeleopExpert  # noqa: E402
from patchdata.experts.teleop_keys import KeyboardDevice  # noqa: E402
from patchdata.rollout import Rollout  # noqa: E402
from patchdata.tasks import make  # noqa: E402
from recorders.config import RecorderConfig  # noqa: E402
from recorders.episode import record_episode  # noqa: E402

METHODS = ("lift-align-lower", "press-and-slide")


def read_piece_line(text: str) -> tuple[int, int, int]:
    """(right mm, away mm, counter-clockwise deg) of the piece from its slot, as a person reads
    them off the panel's Piece line (``4 mm left, 2 mm away from you, turned 9 deg clockwise``)."""

    def amount(pattern: str) -> int:
        m = re.search(pattern, text)
        return int(m.group(1)) if m else 0

    right = amount(r"(\d+) mm right") - amount(r"(\d+) mm left")
    away = amount(r"(\d+) mm away") - amount(r"(\d+) mm towards")
    turn = amount(r"turned (\d+) deg counter") - amount(r"turned (\d+) deg clockwise")
    return right, away, turn


def keys_for(method: str, right: int, away: int, turn: int) -> list[tuple[str, bool, bool]]:
    """The fixed (key, shift, ctrl) sequence a person types from one reading of the panel."""
    if method == "lift-align-lower":
        keys = [("m", True, False)] + [("up", True, True)] * 3
        keys += [("right" if turn > 0 else "left", True, True)] * abs(turn)
        keys += [("left" if right > 0 else "right", False, True)] * abs(right)
        keys += [("down" if away > 0 else "up", False, True)] * abs(away)
        keys += [("down", True, True)] * 6
    else:
        side = "left" if right > 0 else "right"
        keys = [("m", True, False)] + [("down", True, True), (side, False, True)] * 6 + [("down", True, True)] * 3
    return keys + [("space", False, False), ("up", True, False), ("enter", False, False)]


class Person:
    """Reads the Piece line at the hand-over, then types ``method``'s keys (all at once, or one
    every ``every`` reads)."""

    def __init__(self, method: str, every: int) -> None:
        self.method, self.every = method, every
        self.expert: TeleopExpert | None = None
        self.keys: list[tuple[str, bool, bool]] | None = None
        self.reads = 0
        self.panel = ""

    def __call__(self, device: KeyboardDevice) -> None:
        if self.keys is None and self.expert is not None:
            self.panel = dict(self.expert.status())["Piece"]
            self.keys = keys_for(self.method, *read_piece_line(self.panel))
        if self.keys:
            if self.every == 0:
                for key in self.keys:
                    device.tap(*key)
                self.keys = []
            elif self.reads % self.every == 0:
                device.tap(*self.keys.pop(0))
        self.reads += 1


def demonstrate(task, trial: int, seed: int, method: str, every: int) -> tuple[str, int, object]:
    """(the Piece line read, taps typed, the episode's outcome) of one guided hand-over."""
    person = Person(method, every)
    device = KeyboardDevice()
    device.feeders.append(person)
    config = RecorderConfig(mode="patch", expert="keyboard", noise=0.005, teleop=TeleopConfig())
    original = TeleopExpert.start

    def start(expert, task_, obs):  # the person sees the expert's panel from the hand-over on
        original(expert, task_, obs)
        person.expert = expert

    TeleopExpert.start = start
    try:
        result = record_episode(Rollout(task, cameras=(), noise=0.005), trial, seed, config, device=device)
    finally:
        TeleopExpert.start = original
    taps = len(keys_for(method, *read_piece_line(person.panel))) if person.panel else 0
    return person.panel, taps, result


def _ints(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--trials", default="1,3,5", help="trials, e.g. 0-6 (default: 1,3,5)")
    parser.add_argument("--seeds", default="", help="reset seeds (default: the trial's own, as record --episodes gives)")
    parser.add_argument("--every", type=int, default=0, help="type one key every N control steps (default 0: all at once)")
    parser.add_argument("--methods", default=",".join(METHODS))
    args = parser.parse_args()
    task = make("shape-insertion", camera_height=48, camera_width=48)
    seated = {m: [0, 0] for m in args.methods.split(",")}
    for trial in _ints(args.trials):
        for seed in _ints(args.seeds) if args.seeds else [trial]:
            for method in seated:
                panel, taps, result = demonstrate(task, trial, seed, method, args.every)
                if result.review is None:
                    print(f"trial {trial} seed {seed}: no hand-over ({result.outcome.outcome})")
                    continue
                d = result.outcome.details
                ok = result.outcome.reason == "seated"
                seated[method][0] += ok
                seated[method][1] += 1
                print(
                    f"trial {trial} seed {seed} {method:<17} {taps:2d} taps: {result.outcome.outcome:<8} {result.outcome.reason:<15}"
                    f" (in slot {d.get('fraction_in_slot', 0):.0%}, tilt {d.get('tilt_deg', 0):.0f} deg)  read: {panel!r}",
                    flush=True,
                )
    for method, (ok, n) in seated.items():
        print(f"{method}: seated {ok} of {n} (keys {'queued at once' if args.every == 0 else f'one every {args.every} steps'})")
    task.close()


if __name__ == "__main__":
    main()
