"""How far does one fine key step (Ctrl+arrow, 1 mm) move the hand, under DART noise?

A scripted person taps Ctrl+Right and Ctrl+Left alternately (the hand holding the piece in
free space above the board, trial 0, seed 0) through the recorder's teleoperated expert,
headless, with the default beta of 5 mm: once with every operator step given the whole beta
(``noise_fraction`` 10, the behaviour before issue 21) and once with the noise scaled to the
step (the default fraction, 0.5). Per tap it reports the executed setpoint step (the
commanded translation after noise) and the hand's own displacement from that tap to the
next (once it has settled), as mean and max.

Usage::

    uv run python benchmarks/teleop_steps.py              # 60 taps each
    uv run python benchmarks/teleop_steps.py --taps 200
"""

from __future__ import annotations

import argparse

from patchdata._runtime import prepare

prepare()

import numpy as np  # noqa: E402

from patchdata.experts.teleop import TeleopConfig, TeleopExpert  # noqa: E402
from patchdata.experts.teleop_keys import KeyboardDevice  # noqa: E402
from patchdata.rollout import Rollout  # noqa: E402
from patchdata.tasks import make  # noqa: E402


class _Frames:
    """A rollout writer that keeps the frames only."""

    def __init__(self) -> None:
        self.frames = []

    def write_frame(self, frame) -> None:
        self.frames.append(frame)

    def __getattr__(self, name):
        return lambda *a, **k: None


def fine_steps(task, fraction: float, taps: int, beta: float) -> tuple[np.ndarray, np.ndarray]:
    """(executed setpoint step, hand displacement) of each fine tap, metres."""
    rollout = Rollout(task, writer=_Frames(), cameras=(), noise=beta)
    rollout.reset(trial=0, seed=0)
    keys = KeyboardDevice()
    sent = {"taps": False, "done": False}

    def finish(k: KeyboardDevice) -> None:
        if not sent["taps"]:  # typed at once: each waits for the hand to stop
            for i in range(taps):
                k.tap("right" if i % 2 == 0 else "left", ctrl=True)
            sent["taps"] = True
        elif not sent["done"] and not k.pending:
            k.tap("enter")
            k.tap("enter")
            sent["done"] = True

    keys.feeders.append(finish)
    expert = TeleopExpert(task, keys, TeleopConfig(noise_fraction=fraction, budget_s=3600), viewer=False, out=None)
    rollout.run(expert)
    frames = rollout.writer.frames
    tapped = [i for i, f in enumerate(frames) if i > 0 and np.linalg.norm(f.intended[:3]) > 1e-7]
    executed = np.array([np.linalg.norm(frames[i].executed[:3]) for i in tapped])
    ends = tapped[1:] + [len(frames) - 1]
    hand = np.array([np.linalg.norm(np.asarray(frames[j].eef_pos) - frames[i].eef_pos) for i, j in zip(tapped, ends)])
    return executed, hand


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--taps", type=int, default=60)
    parser.add_argument("--beta", type=float, default=0.005)
    args = parser.parse_args()
    task = make("shape-insertion", camera_height=48, camera_width=48)
    print(f"fine step {TeleopConfig().fine_step_m * 1000:g} mm, beta {args.beta * 1000:g} mm, {args.taps} taps, trial 0 seed 0")
    for label, fraction in (
        ("before (whole beta on every step)", 10.0),
        (f"after (fraction {TeleopConfig().noise_fraction:g} of the step)", TeleopConfig().noise_fraction),
    ):
        executed, hand = fine_steps(task, fraction, args.taps, args.beta)
        print(
            f"{label:<38} executed step mean {executed.mean() * 1000:.2f} mm, max {executed.max() * 1000:.2f} mm;"
            f" hand moved mean {hand.mean() * 1000:.2f} mm, max {hand.max() * 1000:.2f} mm"
        )
    task.close()


if __name__ == "__main__":
    main()
