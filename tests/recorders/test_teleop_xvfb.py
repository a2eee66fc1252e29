"""A person at the keyboard, for real: MuJoCo's viewer window under a virtual X display.

``patchdata record --expert keyboard`` runs as a user would start it; keys are typed into
the viewer window with xdotool (real X input events, read by the recorder's pynput
listener), screenshots are taken from the X server. The person follows the on-screen guide
with a fixed key sequence per trial, written from what the hand-over screen shows, on
three trials; every key must reach the recorder and do what the guide says, and the piece
must be seated in all three. A second test opens the operator's
viewer and types every patchdata key into it, checking with the viewer's own API that none
of them changes the viewer (and that its own keys, as a control, do).

Needs Xvfb and xdotool (``.ci/setup`` installs them).
"""

from __future__ import annotations

import json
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

SCENE = (slice(1 / 8, 0.6), slice(0.45, 1.0))
"""Part of the window (fractions of height and width) that no overlay box covers here."""


def _screenshot(display, window: str) -> np.ndarray:
    from PIL import ImageGrab

    geometry = dict(line.split("=") for line in display.xdo("getwindowgeometry", "--shell", window).splitlines())
    x, y, w, h = (int(geometry[k]) for k in ("X", "Y", "WIDTH", "HEIGHT"))
    return np.asarray(ImageGrab.grab(xdisplay=display.name, bbox=(x, y, x + w, y + h)).convert("RGB"))


def _handed_over(display, log, timeout: float) -> str:
    """The viewer window's id, once the recorder has printed the hand-over instructions
    (it sets the camera and the overlay before printing them)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if "your turn" in log.read_text():
            time.sleep(2.0)
            return display.window(timeout=30)
        time.sleep(1.0)
    raise AssertionError(f"no hand-over within {timeout:.0f} s: {log.read_text()[-2000:]}")


def _diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pixels that differ clearly between two screenshots."""
    return np.abs(a.astype(int) - b.astype(int)).max(axis=2) > 40


def _changed(display, window: str, before: np.ndarray, region: tuple[slice, slice], timeout: float) -> np.ndarray:
    """The first screenshot in which more than 2 % of ``region`` (fractions of the window's
    height and width) differs from ``before``."""
    h, w = before.shape[:2]
    rows = slice(int(region[0].start * h), int(region[0].stop * h))
    cols = slice(int(region[1].start * w), int(region[1].stop * w))
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        shot = _screenshot(display, window)
        if _diff(before, shot)[rows, cols].mean() > 0.02:
            return shot
        time.sleep(0.5)
    raise AssertionError(f"nothing changed on screen in {region} within {timeout:.0f} s")


def _settled(display, window: str, timeout: float) -> np.ndarray:
    """A screenshot once the scene stopped changing for two seconds."""
    last = _screenshot(display, window)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        time.sleep(2.0)
        shot = _screenshot(display, window)
        h, w = shot.shape[:2]
        if _diff(last, shot)[int(SCENE[0].start * h) : int(SCENE[0].stop * h), int(SCENE[1].start * w) :].mean() < 0.001:
            return shot
        last = shot
    raise AssertionError(f"the scene kept changing for {timeout:.0f} s")


def _keys(display, window: str, *keys: str, pause: float = 0.6) -> None:
    display.xdo("windowfocus", "--sync", window)
    for key in keys:
        display.xdo("key", key)
        time.sleep(pause)


def _lift_align_lower(turn: str, turns: int, moves: list[tuple[str, int]]) -> list[str]:
    """The on-screen guide's method, as keys: mark the skill; lift the piece 3 mm clear of the
    board; turn it and move it, one degree and one millimetre a tap, by what the hand-over's
    Piece line says; lower it until it drops in (and presses home); let go, lift the hand,
    keep it."""
    return [
        "shift+m",
        *["ctrl+shift+Up"] * 3,
        *[f"ctrl+shift+{turn}"] * turns,
        *[f"ctrl+{key}" for key, n in moves for _ in range(n)],
        *["ctrl+shift+Down"] * 6,
        "space",
        "shift+Up",
        "Return",
    ]


GUIDED = {
    1: _lift_align_lower("Right", 4, [("Right", 4)]),  # "4 mm left, turned 4 deg counter-clockwise"
    3: _lift_align_lower("Right", 0, [("Right", 4), ("Down", 2)]),  # "4 mm left, 2 mm away from you"
    5: _lift_align_lower("Right", 9, [("Left", 3)]),  # "3 mm right, turned 9 deg counter-clockwise"
}
"""Trial -> the keys a person types, following the guide, from what the hand-over screen shows:
the Piece line of the panel (quoted beside each; the recorder's outcome check of the state
the plan left, in the goal view's directions, which the screen shows the same on every run:
the plan part is seeded). No mouse, no pose but what is on screen."""
MAX_TAPS = 40


def _hand_overs(log) -> list[int]:
    """The trials handed over so far, from the recorder's printed "your turn" lines."""
    return [int(line.split("trial ")[1].split(":")[0]) for line in log.read_text().splitlines() if "your turn - trial " in line]


def _next_hand_over(display, log, seen: int, proc, timeout: float) -> tuple[int, str] | None:
    """(trial, window id) of the next hand-over, or None once the recorder has finished."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        trials = _hand_overs(log)
        if len(trials) > seen:
            time.sleep(2.0)
            return trials[seen], display.window(timeout=30)
        if proc.poll() is not None:
            return None
        time.sleep(1.0)
    raise AssertionError(f"no hand-over within {timeout:.0f} s: {log.read_text()[-2000:]}")


def test_a_person_seats_the_piece_following_the_on_screen_guide(display, tmp_path):
    """Six patch episodes; trials 1, 3 and 5 are demonstrated with the guide's keys (each in
    at most 40 taps): each is kept, with its skill start marked, the gripper opened at the end,
    fine steps only, and the piece seated; the others are looked at and discarded."""
    from PIL import Image

    from patchdata.dataset.mcap_episode import read_episode

    out = tmp_path / "human"
    log_path = tmp_path / "record.log"
    log = open(log_path, "w")
    cmd = [
        sys.executable,
        "-m",
        "patchdata",
        "record",
        "--task",
        "shape-insertion",
        "--episodes",
        "6",
        "--expert",
        "keyboard",
        "--camera-size",
        "48",
        "--images",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(cmd, env=display.env(), stdout=log, stderr=subprocess.STDOUT)
    taps: dict[int, int] = {}
    shots: dict[str, np.ndarray] = {}
    try:
        while (found := _next_hand_over(display, log_path, len(taps), proc, timeout=600)) is not None:
            trial, window = found
            keys = GUIDED.get(trial, ["Delete", "Delete"])
            taps[trial] = len(keys)
            if not shots:
                first = _screenshot(display, window)
                _keys(display, window, "plus")  # 30 s more: a message appears top right
                _changed(display, window, first, (slice(0, 1 / 8), slice(2 / 3, 1)), timeout=120)
                shots["handover"] = _settled(display, window, timeout=120)
                _keys(display, window, "shift+h")  # the panels go
                shots["hidden"] = _changed(display, window, shots["handover"], (slice(0, 0.3), slice(0, 0.3)), timeout=120)
                _keys(display, window, "shift+h", *["shift+c"] * 4)  # back, and round the cameras to the goal view
                shots["round"] = _settled(display, window, timeout=120)
            # spaced out: a tap waits for a control step, and the hand settles before the next
            _keys(display, window, *keys, pause=1.2)
        proc.wait(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
        log.close()
    text = log_path.read_text()
    assert proc.returncode == 0, text[-3000:]
    assert set(GUIDED) <= set(taps), f"hand-overs: {sorted(taps)}"
    assert all(taps[t] <= MAX_TAPS for t in GUIDED), taps

    handover = shots["handover"]
    h, w = handover.shape[:2]
    keys_box = handover[: int(h * 0.45), : int(w * 0.38)].mean(axis=2)
    assert (keys_box > 170).mean() > 0.03 and (keys_box < 120).mean() > 0.4, "the key table (top left): light text on a dark box"
    for name, shot in shots.items():  # for a person to look at (docs/images has them)
        Image.fromarray(shot).save(tmp_path / f"{name}.png")
    inset = (slice(h - 270, h - 8), slice(w - 360, w - 8))
    assert _diff(handover, shots["hidden"])[inset].mean() > 0.2, "Shift+H hid the side view inset"
    board = (slice(int(0.12 * h), int(0.4 * h)), slice(int(0.72 * w), int(0.98 * w)))  # the board beyond the piece, which may settle
    assert _diff(handover, shots["round"])[board].mean() < 0.01, "Shift+C four times came back to the same goal view"

    seated = {}
    for ep in out.glob("episodes/episode_*.mcap"):
        episode = read_episode(ep, with_images=False)
        summary = episode.summary
        if summary["trial"] in GUIDED:
            assert summary["review"] == "accepted", summary  # Enter kept it
            seated[summary["trial"]] = (summary["outcome"], summary["reason"])
            expert = np.array([p.startswith("expert_") for p in episode.phase])
            assert "expert_skill" in episode.phase, "Shift+M marked the skill's start"
            assert episode.intended[expert][-1, 7] < 0, "Space opened the gripper"
            steps = np.linalg.norm(episode.intended[expert][1:, :3], axis=1)
            assert np.all(steps[steps > 1e-7] < 0.0105), "fine steps and one 10 mm lift; presses stop at the floor"
        elif summary["trial"] in taps:
            assert summary["review"] == "discarded", summary
    assert text.count("demonstration 1 kept") == len(GUIDED)
    assert sorted(seated) == sorted(GUIDED), seated
    print(f"guided trials' outcomes: {seated}")
    assert all(v == ("success", "seated") for v in seated.values()), f"the guide's keys seat the piece in every guided trial: {seated}"


VIEWER_PROBE = r"""
import json, subprocess, sys, time
from patchdata._runtime import prepare
prepare()
import mujoco
from patchdata.tasks import make
from patchdata.experts.teleop_viewer import TeleopViewer

task = make("shape-insertion", camera_height=48, camera_width=48)
task.reset(trial=0, seed=0)
received = []
viewer = TeleopViewer(task, camera="goal", window=True, on_key=received.append)
handle = viewer.handle

def state():
    sim = handle._sim()
    opt, cam = handle.opt, handle.cam
    return {"flags": opt.flags.tolist(), "geomgroup": opt.geomgroup.tolist(), "sitegroup": opt.sitegroup.tolist(),
            "frame": int(opt.frame), "label": int(opt.label), "cam": [int(cam.type), int(cam.fixedcamid), round(cam.azimuth, 6), round(cam.elevation, 6), round(cam.distance, 6)],
            "ui": [bool(sim.ui0_enable), bool(sim.ui1_enable)], "time": float(task.sim.data.time), "qpos": [round(v, 9) for v in task.sim.data.qpos]}

def settle():
    for _ in range(8):
        viewer.sync()
        time.sleep(0.05)

window = None
while window is None:
    found = subprocess.run(["xdotool", "search", "--onlyvisible", "--name", "MuJoCo"], capture_output=True, text=True).stdout.split()
    window = found[0] if found else time.sleep(0.5)
subprocess.run(["xdotool", "windowfocus", "--sync", window])
settle()
changed = {}
for key in sys.argv[1:]:
    before = state()
    seen = len(received)
    subprocess.run(["xdotool", "key", key])
    deadline = time.monotonic() + 30
    while len(received) == seen and time.monotonic() < deadline:  # the viewer has handled it
        settle()
    while True:                                                    # and the modifiers' partner
        seen = len(received)
        settle()
        if len(received) == seen:
            break
    after = state()
    changed[key] = sorted(k for k in before if before[k] != after[k])
viewer.close()
print("PROBE " + json.dumps(changed))
"""

PATCHDATA_KEYS = [
    "Up",
    "Down",
    "Left",
    "Right",
    "shift+Up",
    "shift+Down",
    "shift+Left",
    "shift+Right",
    "ctrl+Up",
    "ctrl+shift+Left",
    "space",
    "shift+m",
    "shift+c",
    "shift+h",
    "plus",
    "KP_Add",
    "Return",
    "Delete",
    "shift+r",
    "shift+t",
    "shift+g",
]
"""Every patchdata binding as xdotool types it: the demonstration's keys and a person's
take-over (Shift+T) and hand-back (Shift+G) of HG-DAgger."""


def test_no_patchdata_key_triggers_a_viewer_function(display, tmp_path):
    from patchdata.experts.teleop_keys import BINDINGS

    # every binding is typed (with and without Ctrl for motion); the viewer's own m, [ and Esc are the control
    typed = {k.split("+")[-1].lower().replace("return", "enter").replace("plus", "+").replace("kp_add", "+") for k in PATCHDATA_KEYS}
    assert {b.key for b in BINDINGS} <= typed
    probe = tmp_path / "probe.py"
    probe.write_text(VIEWER_PROBE)
    run = subprocess.run(
        [sys.executable, str(probe), *PATCHDATA_KEYS, "m", "bracketleft", "Escape"], env=display.env(), capture_output=True, text=True, timeout=600
    )
    line = next((ln for ln in run.stdout.splitlines() if ln.startswith("PROBE ")), None)
    assert line is not None, run.stdout[-2000:] + run.stderr[-3000:]
    changed = json.loads(line[len("PROBE ") :])
    assert changed.pop("m") == ["flags"], "the control: the viewer's m toggles a rendering flag"
    assert changed.pop("bracketleft") == ["cam"], "the control: the viewer's [ switches to a fixed camera"
    assert changed.pop("Escape") == ["cam"], "the control: the viewer's Esc goes back to the free camera"
    assert all(v == [] for v in changed.values()), {k: v for k, v in changed.items() if v}
