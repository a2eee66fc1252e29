"""A person correcting the learned skill, for real: ``patchdata record --mode corrections
--expert keyboard`` with MuJoCo's viewer window under a virtual X display.

The recorder runs as a user would start it, on the shared tiny hybrid bundle. When it prints
that the skill drives, keys are typed into the viewer window with xdotool (real X input
events, read by the recorder's pynput listener): Shift+T, Shift+Up (a 10 mm raise), Shift+G,
Enter. The episode must hold one take-over segment with the raise in it, logged as decisions,
and the skill driving after it (and before it, unless the machine is so loaded that Shift+T
lands before the skill's first step); Enter ends it.

Needs Xvfb and xdotool (``.ci/setup`` installs them), as tests/recorders/test_teleop_xvfb.py.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(shutil.which("Xvfb") is None or shutil.which("xdotool") is None, reason="needs Xvfb and xdotool (installed by .ci/setup)"),
]

SCREEN = (1440, 900)


@pytest.fixture(scope="module")
def display():
    """A fresh virtual X display, e.g. ``:12``."""
    read, write = os.pipe()
    server = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write), "-screen", "0", f"{SCREEN[0]}x{SCREEN[1]}x24", "-nolisten", "tcp"], pass_fds=(write,), stderr=subprocess.DEVNULL
    )
    os.close(write)
    with os.fdopen(read) as pipe:
        number = pipe.readline().strip()
    assert number, "Xvfb did not start"
    yield f":{number}"
    server.terminate()
    server.wait(timeout=10)


def _env(display: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYNPUT_BACKEND"}  # the tests' dummy backend
    env.update(DISPLAY=display, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    return env


def _xdo(display: str, *args: str, timeout: float = 30) -> str:
    return subprocess.run(["xdotool", *args], env=_env(display), capture_output=True, text=True, timeout=timeout).stdout.strip()


def _wait_for(log, text: str, proc, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in log.read_text():
            return
        if proc.poll() is not None:
            raise AssertionError(f"the recorder ended before {text!r}: {log.read_text()[-3000:]}")
        time.sleep(0.2)
    raise AssertionError(f"no {text!r} within {timeout:.0f} s: {log.read_text()[-3000:]}")


def _window(display: str, timeout: float) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = _xdo(display, "search", "--onlyvisible", "--name", "MuJoCo")
        if found:
            return found.split()[0]
        time.sleep(0.3)
    raise AssertionError(f"no viewer window within {timeout:.0f} s")


def test_a_person_takes_over_from_the_skill_and_hands_back_in_the_viewer(display, hybrid_bundle, tmp_path):
    from patchdata.dataset.mcap_episode import read_episode
    from patchdata.vocabulary import DecisionKind, Phase

    out = tmp_path / "hg"
    log_path = tmp_path / "record.log"
    cmd = [sys.executable, "-m", "patchdata", "record", "--mode", "corrections", "--expert", "keyboard", "--models", str(hybrid_bundle)]
    cmd += ["--trials", "1", "--episodes", "1", "--camera-size", "48", "--images", "--out", str(out)]
    with open(log_path, "w") as log:
        proc = subprocess.Popen(cmd, env=_env(display), stdout=log, stderr=subprocess.STDOUT)
        try:
            _wait_for(log_path, "watch the learned skill", proc, timeout=600)
            window = _window(display, timeout=60)
            time.sleep(3.0)  # the key listener connects to the X server after the window opens
            _xdo(display, "windowfocus", "--sync", window)
            _xdo(display, "key", "shift+t")
            _wait_for(log_path, "take-over 1 after", proc, timeout=120)
            time.sleep(3.0)  # the first tap waits until 12 steps after the take-over
            _xdo(display, "key", "shift+Up")
            time.sleep(4.0)
            _xdo(display, "key", "shift+g")
            _wait_for(log_path, "handed back", proc, timeout=120)
            time.sleep(2.0)  # the skill drives again, then Enter ends the episode
            _xdo(display, "key", "Return")
            _wait_for(log_path, "ended by the operator (Enter)", proc, timeout=120)
            proc.wait(timeout=600)
        finally:
            if proc.poll() is None:
                proc.kill()
    text = log_path.read_text()
    assert proc.returncode == 0, text[-3000:]
    ep = read_episode(out / "episodes" / "episode_000000.mcap", with_images=False)
    phase = np.array(ep.phase)
    person = np.flatnonzero(phase == Phase.EXPERT_TAKEOVER)
    assert person.size > 0 and np.all(np.diff(person) == 1), "one contiguous take-over segment"
    # on a loaded machine Shift+T can land before the skill's first step (take-over after 0
    # skill steps, right after the replan that reached the initiation set); the skill drives after it
    assert phase[person[0] - 1] in (Phase.SKILL, Phase.REPLAN), "the take-over began in the hybrid's finisher"
    assert phase[person[-1] + 1] == Phase.SKILL, "the skill drove after the hand-back"
    raises = ep.intended[person, 2]
    assert np.isclose(raises, 0.01, atol=1e-6).sum() == 1, "Shift+Up: one 10 mm raise while the person drove"
    kinds = [(d["frame_index"], d["kind"]) for d in ep.decisions if d["kind"] in (DecisionKind.TAKEOVER, DecisionKind.HAND_BACK)]
    assert kinds == [(int(person[0]), DecisionKind.TAKEOVER), (int(person[-1]) + 1, DecisionKind.HAND_BACK)]
    assert ep.summary["takeovers"] == 1 and ep.summary["corrected_frames"] == person.size
    assert "corrections: a person took over" in text  # patchdata info's line, printed at the end
