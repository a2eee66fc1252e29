"""Teleoperation at the device level: key events fed to the device object the recorder uses.

A scripted person (:class:`KeyOperator`) watches the true scene through the operator's
camera and taps keys between control steps; the recorder's own Algorithm 1 episode runs the
teleoperated expert headless (no window), with the default DART noise.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from patchdata.experts.scripted import ScriptedInsertionExpert
from patchdata.experts.teleop import Handover, TeleopConfig, TeleopExpert, explain_transition
from patchdata.experts.teleop_keys import BINDINGS, VIEWER_KEYS, KeyboardDevice, viewer_conflicts
from patchdata.experts.teleop_spacemouse import SpaceMouseDevice
from patchdata.experts.teleop_viewer import TeleopViewer, free_camera_axes
from patchdata.rollout import Rollout
from patchdata.tasks import board
from patchdata.tasks.base import grip_yaw
from recorders.config import RecorderConfig
from recorders.episode import record_episode

BETA = 0.005


class _Sink:
    """Keeps frames and decisions (a rollout writer without rendering)."""

    def __init__(self) -> None:
        self.frames, self.decisions = [], []

    def write_frame(self, frame) -> None:
        self.frames.append(frame)

    def write_decision(self, frame_index, kind, details) -> None:
        self.decisions.append((frame_index, kind, details))

    def __getattr__(self, name):
        return lambda *a, **k: None


class KeyOperator:
    """A person at the keyboard who knows the slide-in trick: lift the piece, turn it to the
    slot, bring it beside the slot, put it down, mark the skill, slide it in, let go, lift the
    hand, press Enter. Each call looks at the scene and taps at most a few keys."""

    def __init__(self, task, camera: str = "goal") -> None:
        self.task, self.camera = task, camera
        self.phase, self.wait, self.view = "lift", 0, None
        self.phases: list[str] = []

    def _toward(self, keys, d, coarse_above=0.012, tol=0.0) -> bool:
        right, away = self.view.axes()
        r, a = float(d @ right), float(d @ away)
        size, key = max((abs(r), "right" if r > 0 else "left"), (abs(a), "up" if a > 0 else "down"))
        if size <= tol:
            return False
        keys.tap(key, ctrl=size < coarse_above)
        return True

    def __call__(self, keys: KeyboardDevice) -> None:
        if self.view is None:  # the hand-over: the person looks at the scene
            self.view = TeleopViewer(self.task, self.camera, window=False)
            self.helper = ScriptedInsertionExpert(self.task)
            self.shape = self.task.trial.shape
        self.phases.append(self.phase)
        if self.wait > 0:
            self.wait -= 1
            return
        t, h = self.task, self.helper
        piece = t.piece_pose(self.shape).position
        surface = t.board_pose().position[2] + board.BOARD_HEIGHT
        floor = t.board_pose().position[2] + board.BASE_THICKNESS
        if self.phase == "lift":
            if piece[2] < surface + 0.03:
                keys.tap("up", shift=True)
                self.wait = 1
            else:
                self.phase = "turn"
        elif self.phase == "turn":
            err = h._target_yaw() - grip_yaw(np.array(t.eef_pose().quat))
            err = math.degrees((err + math.pi) % (2 * math.pi) - math.pi)
            if abs(err) > 2.0:
                keys.tap("left" if err > 0 else "right", shift=True, ctrl=abs(err) < 5.0)
                self.wait = 1
            else:
                self.phase = "go"
        elif self.phase == "go":
            start = h._start_xy(t.slot_pose(self.shape), h.approach_direction())
            if self._toward(keys, np.array([start[0] - piece[0], start[1] - piece[1], 0.0]), tol=0.004):
                self.wait = 1
            else:
                self.phase = "lower"
        elif self.phase == "lower":
            if piece[2] > surface + 0.002:
                keys.tap("down", shift=True, ctrl=piece[2] < surface + 0.012)
                self.wait = 1
            else:
                keys.tap("m", shift=True)
                keys.tap("down", shift=True, ctrl=True)
                keys.tap("down", shift=True, ctrl=True)
                self.phase = "slide"
        elif self.phase == "slide":
            slot = t.slot_pose(self.shape).position
            rest = np.array([slot[0] - piece[0], slot[1] - piece[1], 0.0])
            if piece[2] < floor + 0.003 and np.linalg.norm(rest) < 0.003:
                self.phase = "release"
            elif piece[2] > surface + 0.001:
                keys.tap("down", shift=True, ctrl=True)
            else:
                self._toward(keys, rest, coarse_above=0.02, tol=0.0005)
        elif self.phase == "release":
            keys.tap("down", shift=True, ctrl=True)
            keys.tap("space")
            self.phase, self.wait = "retreat", 12
        elif self.phase == "retreat":
            if t.eef_pose().position[2] < surface + 0.08:
                keys.tap("up", shift=True)
                self.wait = 1
            else:
                keys.tap("enter")
                self.phase = "done"


class Script:
    """Taps keys at given reads: ``{read: [(key, shift, ctrl), ...]}``."""

    def __init__(self, taps: dict[int, list[tuple[str, bool, bool]]]) -> None:
        self.taps, self.reads = taps, 0

    def __call__(self, keys: KeyboardDevice) -> None:
        for key, shift, ctrl in self.taps.get(self.reads, []):
            keys.tap(key, shift, ctrl)
        self.reads += 1


# -- keys -------------------------------------------------------------------------------------
def test_no_patchdata_key_is_a_viewer_shortcut():
    import mujoco

    # the viewer's rendering-flag shortcuts come from MuJoCo's own tables: all in VIEWER_KEYS
    for table in (mujoco.mjVISSTRING, mujoco.mjRNDSTRING):
        for _name, _default, shortcut in table:
            if shortcut:
                assert ("", shortcut) in VIEWER_KEYS, shortcut
    assert viewer_conflicts() == []
    assert viewer_conflicts([*BINDINGS[:1], type(BINDINGS[0])("m", command="skill")])[-1].key == "m"


def test_keyboard_device_reads_modifiers_fine_steps_and_commands():
    keys = KeyboardDevice()
    keys.tap("up")
    keys.tap("up", shift=True)
    keys.tap("left", shift=True, ctrl=True)
    keys.tap("m")                      # plain m: the viewer's, ignored with a hint
    keys.tap("m", shift=True)
    keys.tap("+", shift=True)          # + is Shift+= on a US keyboard
    first = keys.read()
    assert list(first.move) == [0.0, 1.0, 0.0] and not first.fine
    assert first.commands == ["skill", "extend"] and first.ignored == ["m"]
    second, third, idle = keys.read(), keys.read(), keys.read()
    assert list(second.move) == [0.0, 0.0, 1.0]
    assert third.turn == 1.0 and third.fine
    assert not idle.moving and idle.commands == []
    for _ in range(10):                # a held key auto-repeats: only a few taps wait
        keys.press("right")
    assert sum(keys.read().moving for _ in range(10)) == KeyboardDevice.MAX_PENDING


def test_spacemouse_reports_move_relative_to_the_view_with_a_dead_zone():
    mouse = SpaceMouseDevice(open_device=False)

    def report(x, y, z, rz):
        raw = [int(v) & 0xFFFF for v in (x, y, z, 0, 0, rz)]
        return [1] + [b for v in raw for b in (v & 0xFF, v >> 8)]

    mouse.feed(report(350, -175, -350, 0))     # right, pushed away (y < 0), lifted (z < 0)
    reading = mouse.read()
    np.testing.assert_allclose(reading.move, [1.0, 0.5, 1.0])
    mouse.feed(report(20, 0, 0, 350))           # below the dead zone; twisted clockwise
    reading = mouse.read()
    np.testing.assert_allclose(reading.move, [0.0, 0.0, 0.0])
    assert reading.turn == -1.0
    mouse.feed([3, 1])                          # left button: gripper
    mouse.feed([3, 3])                          # right button too: skill
    mouse.feed([3, 0])
    assert mouse.read().commands == ["gripper", "skill"]


def test_free_camera_axes_follow_the_view():
    right, away = free_camera_axes(0.0, -90.0)      # straight down, image up = +x
    np.testing.assert_allclose(away, [1, 0, 0], atol=1e-9)
    np.testing.assert_allclose(right, [0, -1, 0], atol=1e-9)
    right, away = free_camera_axes(90.0, -30.0)     # looking along +y
    np.testing.assert_allclose(away, [0, 1, 0], atol=1e-9)
    np.testing.assert_allclose(right, [1, 0, 0], atol=1e-9)


def _pixel(task, camera: str, point) -> np.ndarray:
    """(row, column) of a world point in a task camera's upright image, unrounded."""
    model, data = task.sim.model._model, task.sim.data._data
    cam = model.camera(task.cameras.sources[camera]).id
    local = data.cam_xmat[cam].reshape(3, 3).T @ (np.asarray(point) - data.cam_xpos[cam])
    height = task.cameras.cameras[camera][0]
    focal = (height / 2) / math.tan(math.radians(model.cam_fovy[cam]) / 2)
    return np.array([-focal * local[1] / -local[2], focal * local[0] / -local[2]])


@pytest.mark.parametrize("camera", ["overhead", "angled"])
def test_arrow_keys_move_the_hand_as_it_appears_on_screen(insertion_task, camera):
    task = insertion_task
    rollout = Rollout(task)
    rollout.reset(trial=0, seed=0)
    keys = KeyboardDevice()
    points = {}

    def look(keys):
        points[script.reads] = _pixel(task, camera, task.eef_pose().position)

    script = Script({1: [("up", False, False)] * 3, 25: [("right", False, False)] * 3, 49: [("enter", False, False)] * 2})
    keys.feeders += [look, script]
    expert = TeleopExpert(task, keys, TeleopConfig(camera=camera), viewer=False, out=None)
    result = rollout.run(expert)
    assert result.review == "accepted"
    up, right = points[24] - points[1], points[48] - points[25]
    assert up[0] < -1 and abs(up[1]) < abs(up[0]) / 3, f"Up moved the hand by {up} (row, col) in {camera}"
    assert right[1] > 1 and abs(right[0]) < right[1] / 3, f"Right moved the hand by {right} (row, col) in {camera}"


# -- the hand-over and DART noise -------------------------------------------------------------
def _demo(task, feeder, noise=BETA, trial=0, **teleop):
    keys = KeyboardDevice()
    keys.feeders.append(feeder)
    sink = _Sink()
    config = RecorderConfig(mode="full-demo", expert="keyboard", noise=noise, teleop=TeleopConfig(**teleop))
    result = record_episode(Rollout(task, writer=sink, cameras=(), noise=noise), trial, trial, config, device=keys)
    return result, sink


def test_scripted_keys_lift_move_and_insert_the_piece(insertion_task):
    task = insertion_task
    operator = KeyOperator(task)
    result, sink = _demo(task, operator)
    assert operator.phase == "done", operator.phases[-5:]
    assert result.finisher == "plan_done" and result.review == "accepted" and result.redos == 0
    assert (result.outcome.outcome, result.outcome.reason) == ("success", "seated"), result.outcome
    expert = [f for f in sink.frames if f.phase.startswith("expert_")]
    assert expert and expert[0].phase == "expert_reset" and expert[-1].phase == "expert_skill"
    assert expert[0].intended[7] > 0, "the hand-over keeps the gripper closed on the piece"
    # every tap is one intended step of 10 mm or 1 mm; the executed one adds at most beta per axis
    moves = np.array([f.intended[:3] for f in expert[1:]])
    lengths = np.linalg.norm(moves, axis=1)
    taps = lengths[lengths > 1e-7]
    assert np.all(np.isclose(taps, 0.01, atol=1e-6) | np.isclose(taps, 0.001, atol=1e-6)), sorted(set(taps.round(5)))
    diff = np.array([f.executed[:3] - f.intended[:3] for f in expert])
    assert np.abs(diff).max() <= BETA + 1e-9
    holds = lengths <= 1e-7
    assert holds.any() and np.all(diff[1:][holds] == 0), "no noise on a hold"
    assert np.all(diff[0] == 0), "the first step moves the setpoint to the hand, without noise"


@pytest.mark.slow
def test_an_idle_operator_leaves_the_hand_where_it_is(insertion_task):
    task = insertion_task
    where = {}

    def idle(keys):
        n = where.setdefault("reads", 0)
        if n == 0:
            where["start"] = task.eef_pose().position
        if n == 600:
            where["end"] = task.eef_pose().position
            keys.tap("enter")
            keys.tap("enter")
        where["reads"] = n + 1

    result, sink = _demo(task, idle)
    assert result.review == "accepted" and result.finisher_steps == 601
    moved = np.linalg.norm(where["end"] - where["start"])
    bound = BETA * math.sqrt(3)   # the most one noisy step could move the setpoint
    print(f"idle 600 steps: the hand moved {moved * 1000:.2f} mm (one step's noise bound {bound * 1000:.1f} mm)")
    assert moved < bound
    assert all(np.all(f.executed == f.intended) for f in sink.frames if f.phase.startswith("expert_"))


def test_time_is_extended_with_plus_and_the_take_waits_when_it_is_up(insertion_task):
    task = insertion_task
    rollout = Rollout(task)
    rollout.reset(trial=2, seed=0)
    keys = KeyboardDevice()
    # 1 s is 20 steps: the take waits (no steps) from read 21 on; + at read 25 gives 10 more
    keys.feeders.append(Script({25: [("+", False, False)], 40: [("enter", False, False)] * 2}))
    expert = TeleopExpert(task, keys, TeleopConfig(budget_s=1.0, extend_s=0.5), viewer=False, out=None)
    result = rollout.run(expert)
    assert result.review == "accepted"
    assert result.steps == 1 + 30 and expert.extensions == 1 and expert.summary()["budget_steps"] == 30


def test_instructions_and_overlay_say_keys_phase_why_and_time_left(insertion_task):
    task = insertion_task
    rollout = Rollout(task)
    rollout.reset(trial=0, seed=0)
    printed = []
    keys = KeyboardDevice()
    keys.feeders.append(Script({3: [("m", True, False)], 5: [("m", False, False)], 6: [("enter", False, False)]}))
    handover = Handover(reason="handover", message="plan step 22 (insert): the robot touched something", gripper=1.0, trial=task.describe_trial(0))
    expert = TeleopExpert(task, keys, TeleopConfig(), handover, viewer=False, out=printed.append)
    seen = []
    keys.feeders.append(lambda k: seen.append(expert.overlay()))
    rollout.run(expert)
    text = printed[0]
    for words in ("your turn", "plan step 22 (insert)", "Shift+M", "Enter", "Delete", "Shift+R", "120 s", "hold Ctrl"):
        assert words in text, words
    assert "Ctrl+q" not in text and "pitch" not in text, "no key patchdata ignores is advertised"
    corners = {corner: (left, right) for corner, left, right in seen[0]}
    assert "patchdata keys" in corners["top left"][0] and "Shift+Up/Down" in corners["top left"][0]
    status = "\n".join(corners["bottom left"])
    assert "plan step 22 (insert)" in status and "Time left" in status and "reset:" in status and "closed" in status
    after_m = {corner: left for corner, left, _ in seen[5]}
    assert "skill:" in "\n".join(seen[5][1][1:]) and "the skill starts here" in after_m["top right"]
    assert "viewer's" in {corner: left for corner, left, _ in seen[6]}["top right"], "a plain m gets a hint"
    assert printed[-1].startswith("patchdata: demonstration 1 kept")


def test_the_failure_is_explained_in_words():
    from patchdata.anomaly import RobotState, Transition

    s = RobotState(np.zeros(3), np.array([0, 0, 0, 1.0]), False)
    t = Transition(22, "insert", s, np.zeros(8), s, s, 0.012, 0.0, 0.005, 0.0, 1.96, "unexpected", "position+unexpected_contact")
    text = explain_transition(t)
    assert text.startswith("plan step 22 (insert): ") and "12 mm" in text and "10 mm" in text and "touched" in text
