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


def _wait_for(log, text: str, proc, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in log.read_text():
            return
        if proc.poll() is not None:
            raise AssertionError(f"the recorder ended before {text!r}: {log.read_text()[-3000:]}")
        time.sleep(0.2)
    raise AssertionError(f"no {text!r} within {timeout:.0f} s: {log.read_text()[-3000:]}")


def test_a_person_takes_over_from_the_skill_and_hands_back_in_the_viewer(display, hybrid_bundle, tmp_path):
    from patchdata.dataset.mcap_episode import read_episode
    from patchdata.vocabulary import DecisionKind, Phase

    out = tmp_path / "hg"
    log_path = tmp_path / "record.log"
    cmd = [sys.executable, "-m", "patchdata", "record", "--mode", "corrections", "--expert", "keyboard", "--models", str(hybrid_bundle)]
    cmd += ["--trials", "1", "--episodes", "1", "--camera-size", "48", "--images", "--out", str(out)]
    with open(log_path, "w") as log:
        proc = subprocess.Popen(cmd, env=display.env(), stdout=log, stderr=subprocess.STDOUT)
        try:
            _wait_for(log_path, "watch the learned skill", proc, timeout=600)
            window = display.window(timeout=60)
            time.sleep(3.0)  # the key listener connects to the X server after the window opens
            display.xdo("windowfocus", "--sync", window)
            display.xdo("key", "shift+t")
            _wait_for(log_path, "take-over 1 after", proc, timeout=120)
            time.sleep(3.0)  # the first tap waits until 12 steps after the take-over
            display.xdo("key", "shift+Up")
            time.sleep(4.0)
            display.xdo("key", "shift+g")
            _wait_for(log_path, "handed back", proc, timeout=120)
            time.sleep(2.0)  # the skill drives again, then Enter ends the episode
            display.xdo("key", "Return")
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
