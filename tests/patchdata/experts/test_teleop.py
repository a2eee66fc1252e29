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
        if keys.pending:  # the last tap has not been done yet: watch
            return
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
            elif not self._toward(keys, rest, coarse_above=0.02, tol=0.0005):
                keys.tap("down", shift=True, ctrl=True)  # over the hole: press it in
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
    keys.tap("m")  # plain m: the viewer's, ignored with a hint
    keys.tap("m", shift=True)
    keys.tap("+", shift=True)  # + is Shift+= on a US keyboard
    first = keys.read()
    assert list(first.move) == [0.0, 1.0, 0.0] and not first.fine
    assert first.commands == [] and first.ignored == ["m"], "commands wait behind the taps typed before them"
    held = keys.read(taps=False)
    assert not held.moving and held.commands == [], "a tap held back holds back what was typed after it"
    second, third, fourth, idle = keys.read(), keys.read(), keys.read(), keys.read()
    assert list(second.move) == [0.0, 0.0, 1.0]
    assert third.turn == 1.0 and third.fine
    assert fourth.commands == ["skill", "extend"] and not fourth.moving
    assert not idle.moving and idle.commands == []
    for _ in range(10):  # a held key auto-repeats: only a few taps wait
        keys.press("right")
    assert sum(keys.read().moving for _ in range(10)) == KeyboardDevice.MAX_PENDING


def test_spacemouse_reports_move_relative_to_the_view_with_a_dead_zone():
    mouse = SpaceMouseDevice(open_device=False)

    def report(x, y, z, rz):
        raw = [int(v) & 0xFFFF for v in (x, y, z, 0, 0, rz)]
        return [1] + [b for v in raw for b in (v & 0xFF, v >> 8)]

    mouse.feed(report(350, -175, -350, 0))  # right, pushed away (y < 0), lifted (z < 0)
    reading = mouse.read()
    np.testing.assert_allclose(reading.move, [1.0, 0.5, 1.0])
    mouse.feed(report(20, 0, 0, 350))  # below the dead zone; twisted clockwise
    reading = mouse.read()
    np.testing.assert_allclose(reading.move, [0.0, 0.0, 0.0])
    assert reading.turn == -1.0
    mouse.feed([3, 1])  # left button: gripper
    mouse.feed([3, 3])  # right button too: skill
    mouse.feed([3, 0])
    assert mouse.read().commands == ["gripper", "skill"]


def test_free_camera_axes_follow_the_view():
    right, away = free_camera_axes(0.0, -90.0)  # straight down, image up = +x
    np.testing.assert_allclose(away, [1, 0, 0], atol=1e-9)
    np.testing.assert_allclose(right, [0, -1, 0], atol=1e-9)
    right, away = free_camera_axes(90.0, -30.0)  # looking along +y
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

    # three taps each: a tap waits for the hand to stop, at most 24 steps
    script = Script({1: [("up", False, False)] * 3, 81: [("right", False, False)] * 3, 161: [("enter", False, False)] * 2})
    keys.feeders += [look, script]
    expert = TeleopExpert(task, keys, TeleopConfig(camera=camera), viewer=False, out=None)
    result = rollout.run(expert)
    assert result.review == "accepted"
    up, right = points[80] - points[1], points[160] - points[81]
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
    # every tap is one intended step of 10 mm or 1 mm, or one whose vertical part the floor (the
    # press depth below a hand in contact) changed; the executed one adds at most beta per axis
    moves = np.array([f.intended[:3] for f in expert[1:]])
    lengths = np.linalg.norm(moves, axis=1)
    tapped = lengths > 1e-7
    full = np.isclose(lengths, 0.01, atol=1e-6) | np.isclose(lengths, 0.001, atol=1e-6)
    sideways = np.linalg.norm(moves[:, :2], axis=1)
    # cut at the floor, or a setpoint already below it brought back up (at most the press depth)
    pressed = (((moves[:, 2] < 0) & (moves[:, 2] > -0.01 - 1e-6)) | ((moves[:, 2] > 0) & (moves[:, 2] <= TeleopConfig().press_depth_m + 1e-6))) & (
        np.isclose(sideways, 0, atol=1e-7) | np.isclose(sideways, 0.001, atol=1e-6) | np.isclose(sideways, 0.01, atol=1e-6)
    )
    assert np.all(full[tapped] | pressed[tapped]), moves[tapped & ~full & ~pressed].round(6).tolist()
    assert full[tapped].mean() > 0.5, "most taps are whole steps"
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
    bound = BETA * math.sqrt(3)  # the most one noisy step could move the setpoint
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


# -- noise at the step's scale, no wind-up, the view, feedback ---------------------------------
def _expert_run(task, feeder, trial=0, device=None, **teleop):
    """A take of the teleoperated expert on a rollout with the default DART beta; the frames."""
    rollout = Rollout(task, writer=_Sink(), cameras=(), noise=BETA)
    rollout.reset(trial=trial, seed=0)
    keys = device or KeyboardDevice()
    (keys.keys if hasattr(keys, "keys") else keys).feeders.append(feeder)
    expert = TeleopExpert(task, keys, TeleopConfig(**teleop), viewer=False, out=None)
    result = rollout.run(expert)
    return expert, result, rollout.writer.frames


def test_dart_noise_is_scaled_to_the_operators_step(insertion_task):
    taps = {2 + 3 * i: [("right", False, True)] for i in range(30)} | {100 + 3 * i: [("up", True, False)] for i in range(5)}
    _, _, frames = _expert_run(insertion_task, Script(taps | {130: [("enter", False, False)] * 2}))
    intended = np.array([f.intended[:3] for f in frames[1:]])
    noise = np.abs(np.array([f.executed[:3] for f in frames[1:]]) - intended).max(axis=1)
    length = np.linalg.norm(intended, axis=1)
    fine, coarse = np.isclose(length, 0.001, atol=1e-9), np.isclose(length, 0.01, atol=1e-9)
    assert fine.sum() == 30 and coarse.sum() == 5
    assert noise[fine].max() <= 0.0005 + 1e-12 and noise[fine].max() > 0.0003, "a 1 mm step gets at most half a millimetre"
    assert noise[coarse].max() <= BETA + 1e-12 and noise[coarse].max() > 0.003, "a 10 mm step keeps the authors' 5 mm"
    _, _, before = _expert_run(insertion_task, Script(taps | {130: [("enter", False, False)] * 2}), noise_fraction=10.0)
    old = np.array([np.abs(f.executed[:3] - f.intended[:3]).max() for f in before[1:] if np.isclose(np.linalg.norm(f.intended[:3]), 0.001)])
    assert old.max() > 0.003, "a fraction of 10 gives every step the whole beta, as before"


def test_the_scripted_experts_noise_is_drawn_as_before():
    from patchdata.control import GeneratorController
    from patchdata.experts import DartNoise

    action = np.array([0.004, -0.002, 0.001, 0, 0, 0, 1.0, 1.0])
    mine, theirs = DartNoise(BETA, np.random.default_rng([3, 7])), np.random.default_rng([3, 7])
    executed = GeneratorController(lambda: iter(())).execute(action, mine)
    np.testing.assert_array_equal(executed[:3], action[:3] + theirs.uniform(-BETA, BETA, 3))


def test_pressing_down_does_not_wind_up_and_one_tap_lifts_the_hand(insertion_task):
    task = insertion_task
    seen = []
    presses = Script({2 + 25 * i: [("down", True, False)] for i in range(20)} | {520: [("up", True, False)], 560: [("enter", False, False)] * 2})

    def watch(keys):
        obs = task.observe()
        seen.append((obs.contact, obs.eef_pos[2], task.commanded_position()[2]))
        presses(keys)

    _expert_run(task, watch, trial=2)  # twenty 10 mm presses from 19 cm above the board
    # the step after a reading in contact puts the setpoint at most the press depth below the hand
    contact = [(hand, after[2]) for (c, hand, _), after in zip(seen[:520], seen[1:521]) if c]
    assert len(contact) > 10, "the presses reach the board"
    depth = max(hand - cmd for hand, cmd in contact)
    assert depth <= TeleopConfig().press_depth_m + 1e-9, f"in contact the setpoint went {depth * 1000:.1f} mm below the hand"
    lifted = seen[559][1] - seen[519][1]
    assert lifted > 0.005, f"one Shift+Up after pressing lifted the hand only {lifted * 1000:.1f} mm"


def test_the_views_are_framed_from_perceived_poses_across_the_gap():
    from patchdata.experts.teleop_viewer import handover_views

    base = np.array([-0.56, 0.0, 0.9])
    slot, piece = np.array([0.0, -0.2, 0.82]), np.array([0.0, 0.1, 0.82])
    main, side = handover_views(slot, piece, base)
    right, away = free_camera_axes(main.azimuth, main.elevation)
    assert abs(float(right @ (slot - piece))) > 0.29, "piece and slot side by side on screen"
    assert float(away @ (np.array(main.lookat) - base)) < 0, "the camera stands on the side away from the robot"
    assert abs((side.azimuth - main.azimuth) % 180 - 90) < 1e-6, "the side view is a quarter turn away"
    moved, _ = handover_views(slot + [0.05, 0, 0], piece + [0.05, 0, 0], base)
    np.testing.assert_allclose(np.array(moved.lookat) - main.lookat, [0.05, 0, 0], atol=1e-12)
    # a patch hand-over (piece on the slot's edge): square to the slot's own axes, the one
    # nearest the fingers' closing axis running left-right on screen, whatever the fingers' error
    yaw = math.radians(30.0)
    for fingers_deg in (20.0, 40.0, 200.0):
        f = math.radians(fingers_deg)
        near, _ = handover_views(slot, slot + [0.002, 0.003, 0], base, np.array([math.cos(f), math.sin(f), 0.0]), target_yaw=yaw)
        right, _ = free_camera_axes(near.azimuth, near.elevation)
        assert abs(abs(float(right @ [math.cos(yaw), math.sin(yaw), 0.0])) - 1.0) < 1e-9, (fingers_deg, right)
    unsnapped, _ = handover_views(slot, slot + [0.002, 0.003, 0], base, np.array([math.cos(0.35), math.sin(0.35), 0.0]))
    assert abs(abs(float(free_camera_axes(unsnapped.azimuth, unsnapped.elevation)[0] @ [math.cos(yaw), math.sin(yaw), 0.0])) - 1.0) > 1e-3


def test_where_the_piece_is_reads_in_the_views_directions():
    from patchdata.experts.teleop import where_line

    right, away = np.array([0.0, 1.0, 0.0]), np.array([-1.0, 0.0, 0.0])
    assert where_line(np.array([-0.002, -0.004, 0.0]), right, away, 9.2) == "4 mm left, 2 mm away from you, turned 9 deg counter-clockwise"
    assert where_line(np.array([0.003, 0.0004, 0.0]), right, away, -4.0) == "3 mm towards you, turned 4 deg clockwise"
    assert where_line(np.array([0.0002, 0.0001, 0.0]), right, away, 0.3) == "right over the slot"
    assert where_line(np.array([0.0, 0.006, 0.0]), right, away, None) == "6 mm right", "a round piece has no turn"


def test_the_viewer_uses_the_observation_not_the_true_state(insertion_task):
    from patchdata.geometry import Pose

    task = insertion_task
    task.reset(trial=0, seed=0)
    objects = dict(task.observe().objects)
    key = task.target_key()
    shifted = {**objects, key: Pose.of(np.asarray(objects[key].position) + [0.03, 0.0, 0.0])}
    a, b = TeleopViewer(task, window=False, objects=objects), TeleopViewer(task, window=False, objects=shifted)
    np.testing.assert_allclose(b.goal - a.goal, [0.03, 0.0, 0.0])
    assert not np.allclose(a.goal, task.true_objects()[key].position), "the marker is at the perceived goal"


def test_shift_c_brings_back_the_goal_view_as_the_person_left_it_and_shift_h_hides_panels(insertion_task):
    task = insertion_task
    task.reset(trial=0, seed=0)
    viewer = TeleopViewer(task, window=False, objects=task.observe().objects)
    viewer._cam.azimuth += 40.0  # as a mouse drag would
    viewer._cam.distance *= 1.5
    turned = (viewer._cam.azimuth, viewer._cam.distance)
    axes = viewer.axes()
    for _ in viewer.cameras:
        viewer.next_camera()
    assert viewer.camera == "goal" and (viewer._cam.azimuth, viewer._cam.distance) == turned
    np.testing.assert_allclose(viewer.axes()[0], axes[0])
    assert abs((viewer.side_view().azimuth - viewer._cam.azimuth) % 180 - 90) < 1e-6, "the inset follows the turned view"
    assert viewer.inset_image().shape[:2] == (270, 360)
    assert viewer.toggle_panels() is False and viewer.toggle_panels() is True


def test_the_panel_shows_the_outcome_check_live_and_takes_after_a_redo(insertion_task):
    task = insertion_task
    seen = []
    keys = KeyboardDevice()
    taps = {3: [("r", True, False)] * 2, 8: [("enter", False, False)] * 2}
    expert_box = {}

    def look(k):
        if "expert" in expert_box:
            seen.append(dict(expert_box["expert"].status()))

    keys.feeders += [Script(taps), look]
    rollout = Rollout(task)
    rollout.reset(trial=0, seed=0)
    expert = TeleopExpert(task, keys, TeleopConfig(), viewer=False, out=None)
    expert_box["expert"] = expert
    printed = []
    expert.out = printed.append
    rollout.run(expert)
    assert seen[1]["Piece"].startswith("not in the slot (tilt") and "offset" in seen[1]["Piece"]
    assert " mm " in seen[1]["Piece"].split("; ")[1], "where the piece is, in the view's directions"
    assert "beside the slot" in seen[1]["Next"]
    assert seen[-1]["Demonstration"].startswith("take 2 of demonstration 1")
    assert printed[-1].startswith("patchdata: take 2 of demonstration 1 kept"), printed[-1]
    from patchdata.experts.teleop import judge_line
    from patchdata.tasks.outcome import Outcome

    assert judge_line(Outcome("success", "seated", {"fraction_in_slot": 1.0, "tilt_deg": 0.4, "offset_from_slot_m": 0.001})).startswith("SEATED")
    assert "partly in the slot: 45%" in judge_line(
        Outcome("partial", "not_fully_seated", {"fraction_in_slot": 0.45, "tilt_deg": 2.0, "offset_from_slot_m": 0.003})
    )


def test_a_spacemouse_deflection_gets_noise_scaled_to_its_step(insertion_task):
    mouse = SpaceMouseDevice(open_device=False)
    half = [1] + [b for v in (175, 0, 0, 0, 0, 0) for b in ((v & 0xFFFF) & 0xFF, (v & 0xFFFF) >> 8)]
    still = [1] + [0] * 12

    def drive(keys):
        drive.reads = getattr(drive, "reads", 0) + 1
        mouse.feed(half if 2 <= drive.reads < 12 else still)
        if drive.reads == 20:
            keys.tap("enter")
            keys.tap("enter")

    _, _, frames = _expert_run(insertion_task, drive, device=mouse)
    moving = [f for f in frames[1:] if np.linalg.norm(f.intended[:3]) > 1e-7]
    assert len(moving) == 10 and all(np.isclose(np.linalg.norm(f.intended[:3]), 0.005) for f in moving), "half a deflection: 5 mm a step"
    assert max(np.abs(f.executed[:3] - f.intended[:3]).max() for f in moving) <= 0.0025 + 1e-12
