"""The observation-only demonstrator: its choices are a function of the skill's observation row,
and the learned skill's input builder reads nothing but the observation (the ground rule)."""

from __future__ import annotations

import numpy as np
import pytest

from patchdata.experts.observed import (
    RELEASE_HOLD,
    SEARCH_PHASES,
    SearchConfig,
    gripper_command,
    observation_row,
    raster_lead,
    search_done,
    search_output,
    search_phase,
    skill_target,
    spiral_lead,
)
from patchdata.geometry import Pose
from patchdata.models.features import SKILL_COLUMN, SKILL_OBSERVATION_COLUMNS, TouchDown, lead_action, lead_targets
from patchdata.tasks.base import Observation, down_quat


def _obs(eef=(0.03, 0.0, 0.9), width=0.0114, contact=False, slot=(0.0, 0.0, 0.88), piece_yaw=0.0, close=True) -> Observation:
    objects = {"slot/circle": Pose.of(np.array(slot)), "piece/circle": Pose.of(np.array(eef) - [0, 0, 0.023], down_quat(piece_yaw))}
    if close:
        objects["close/slot/circle"] = Pose.of(np.array(slot) + [0.001, 0.0, 0.0])
    return Observation(np.array(eef, dtype=float), down_quat(0.0), width, contact, np.zeros(3), np.zeros(7), objects, commanded_pos=np.array(eef, dtype=float))


def test_the_skill_acts_on_the_close_range_reading_where_there_is_one():
    assert np.allclose(skill_target(_obs(), "slot/circle").position[0], 0.001)
    assert np.allclose(skill_target(_obs(close=False), "slot/circle").position[0], 0.0)


def test_the_observation_row_is_built_from_the_observation_alone():
    """Two observations that agree in every observed field give the same row, whatever the
    world behind them: the builder has no other input (no task, no simulator)."""
    a = observation_row(_obs(), "slot/circle", ("piece/circle", 0.0), TouchDown())
    b = observation_row(_obs(), "slot/circle", ("piece/circle", 0.0), TouchDown())
    assert a.shape == (len(SKILL_OBSERVATION_COLUMNS),)
    assert np.array_equal(a, b)
    moved = observation_row(_obs(slot=(0.002, 0.0, 0.88)), "slot/circle", ("piece/circle", 0.0), TouchDown())
    assert not np.array_equal(a, moved)


def test_the_learned_skill_reads_no_true_state():
    """The deployed skill gets a task object that only names its target and carried piece:
    any other attribute (true poses, the simulator) raises, and the skill still acts."""
    from eval.learned import ObservationSkillController
    from patchdata.models.specs import SkillSpec
    from patchdata.vocabulary import Frame

    class NamesOnly:
        def target_key(self):
            return "slot/circle"

        def held_object(self):
            return ("piece/circle", 0.0)

        def __getattr__(self, name):
            raise AssertionError(f"the skill read task.{name}")

    class ConstantForest:
        def predict(self, X):
            assert X.shape == (1, len(SKILL_OBSERVATION_COLUMNS))
            return np.array([[0.0, 0.0, -0.001, 0.0, 1.0]])

    spec = SkillSpec(inputs="observation", columns=SKILL_OBSERVATION_COLUMNS, camera=None, image_size=None, frame=Frame.RELATIVE, action_encoding=None)
    skill = ObservationSkillController(ConstantForest(), spec)
    skill.start(NamesOnly(), _obs())
    command = skill.act(_obs(), {})
    assert command is not None and command.action.shape == (8,)
    assert command.action[2] == pytest.approx(-0.001)


def test_touch_down_ignores_a_one_step_force_spike_and_replays_as_it_runs_live():
    z = np.array([0.9, 0.89, 0.88, 0.88, 0.88, 0.875, 0.87])
    contact = np.array([0, 1, 0, 1, 1, 1, 1], dtype=bool)
    latch = TouchDown()
    live = np.array([latch.update(zi, ci) for zi, ci in zip(z, contact)])
    assert np.array_equal(live, TouchDown.replay(z, contact))
    assert live[:, 0].tolist() == [0, 0, 0, 0, 0, 1, 1]  # the third contact in a row latches
    assert live[-1, 1] == pytest.approx(0.87 - 0.875)


def test_lead_targets_invert_lead_actions():
    rng = np.random.default_rng(0)
    out = np.column_stack([rng.normal(0, 0.003, (5, 3)), rng.normal(0, 0.05, 5), np.sign(rng.normal(size=5))])
    eef, commanded = rng.normal(0, 0.1, (5, 3)), rng.normal(0, 0.1, (5, 3))
    quat = np.array([down_quat(y) for y in rng.uniform(-1, 1, 5)])
    yaw = rng.uniform(-0.2, 0.2, 5)
    action = lead_action(out, eef, quat, commanded, yaw)
    assert np.allclose(lead_targets(action, commanded, eef, quat, yaw), out, atol=1e-9)


def _row(**values) -> np.ndarray:
    row = np.zeros(len(SKILL_OBSERVATION_COLUMNS))
    row[SKILL_COLUMN["rel_yaw_c2"]] = 1.0
    row[SKILL_COLUMN["gripper_width"]] = 0.0114
    for name, value in values.items():
        row[SKILL_COLUMN[name]] = value
    return row


def test_the_phases_follow_what_is_observed():
    cfg = SearchConfig()
    assert search_phase(_row(), cfg) == "approach"
    assert search_phase(_row(touched=1, sink=-0.002), cfg) == "slide"
    assert search_phase(_row(touched=1, sink=-0.011), cfg) == "release"
    assert search_phase(_row(touched=1, sink=-0.011, gripper_width=0.03), cfg) == "retreat"
    assert set(SEARCH_PHASES) == {"approach", "slide", "release", "retreat"}
    assert search_done(_row(touched=1, sink=0.06, gripper_width=0.05), cfg)


def test_the_slide_aims_the_piece_and_the_release_needs_an_observed_seating():
    cfg = SearchConfig()
    out = search_output(_row(touched=1, rel_x=0.03, held_dx=-0.002), cfg)
    assert out[0] == pytest.approx(-cfg.slide_step_m) and out[2] == pytest.approx(-cfg.press_m) and out[4] == 1.0
    still_closed = search_output(_row(touched=1, rel_x=0.0, sink=-0.006), cfg)
    assert still_closed[4] == 1.0
    assert search_output(_row(touched=1, sink=-0.011), cfg)[4] == -1.0


def test_the_release_opens_only_as_wide_as_freeing_the_knob_needs():
    cfg = SearchConfig()
    assert search_output(_row(touched=1, sink=-0.011, gripper_width=0.03), cfg)[4] == RELEASE_HOLD
    assert gripper_command(0.4, 0.011, cfg) == 1.0
    assert gripper_command(-0.4, 0.015, cfg) == -1.0
    assert gripper_command(-1.0, cfg.open_width_m + 0.001, cfg) == RELEASE_HOLD
    assert gripper_command(0.2, 0.03, cfg) == 1.0  # a predicted close still closes


def test_the_approach_turns_the_piece_in_the_air_before_lowering_it():
    cfg = SearchConfig()
    turning = search_output(_row(held_yaw_error=0.3), cfg)
    assert turning[3] == pytest.approx(-cfg.turn_step_rad) and turning[2] == 0.0
    aligned = search_output(_row(held_yaw_error=0.0), cfg)
    assert aligned[2] == pytest.approx(-cfg.descend_m)


def test_the_raster_covers_its_box_lane_by_lane():
    cfg = SearchConfig(strategy="raster")
    half = cfg.half_box_m
    assert raster_lead(-half - 0.01, -half, cfg)[0] > 0  # first lane runs +u
    du, dv = raster_lead(half + 0.001, -half, cfg)
    assert du == 0.0 and dv > 0  # end of the lane: on to the next
    assert raster_lead(0.0, -half + cfg.lane_spacing_m, cfg)[0] < 0  # the second lane runs back
    assert raster_lead(0.0, -half, cfg, force_u=cfg.blocked_n + 1)[1] > 0  # blocked: next lane


def test_the_raster_can_centre_its_box_on_the_held_piece():
    """With ``raster_on_piece`` the box follows the piece's perceived centre: a hand at the
    box's far end with the knob held 3 mm behind the piece's centre is still inside the lane."""
    from dataclasses import replace

    cfg = replace(SearchConfig(), strategy="raster", half_box_m=0.004, lane_spacing_m=0.0015)
    row = _row(touched=1, rel_x=0.0045, rel_y=-0.004, held_dx=-0.003)
    assert search_output(row, cfg)[1] > 0  # the hand is past the box's end: next lane
    on_piece = search_output(row, replace(cfg, raster_on_piece=True))
    assert on_piece[0] > 0 and abs(on_piece[1]) < cfg.slide_step_m / 2  # the piece is not: stroke on


@pytest.mark.slow
def test_the_observed_demonstrator_inserts_from_a_model_failure(insertion_task):
    """Algorithm 1 on trial 9 (circle): the plan fails, the demonstrator finishes from there."""
    from patchdata.anomaly import AnomalyDetector
    from patchdata.control import GeneratorController
    from patchdata.episode import run_episode
    from patchdata.rollout import Rollout

    task = insertion_task
    rollout = Rollout(task, AnomalyDetector(), noise=0.005)

    def finisher(reason):
        return GeneratorController(task.spec.make_observed_expert(task).actions) if reason in ("handover", "no_plan") else None

    result = run_episode(rollout, 9, 9, task.spec.make_planner, handover=lambda t: t.unexpected, finisher=finisher, finisher_max_steps=600)
    assert result.finisher == "handover"
    assert result.outcome.outcome == "success"
    assert SearchConfig().open_width_m < task.gripper_width() < 0.05  # released, but not opened to the full 8 cm


def test_the_toward_frame_turns_the_slide_into_one_value():
    from patchdata.models.features import from_toward_frame, to_toward_frame

    cfg = SearchConfig()
    rows = np.array([_row(touched=1, rel_x=x, rel_y=y) for x, y in [(0.03, 0.0), (0.0, -0.02), (-0.01, 0.012)]])
    outs = np.array([search_output(r, cfg) for r in rows])
    toward = to_toward_frame(outs, rows)
    assert np.allclose(toward[:, 0], cfg.slide_step_m) and np.allclose(toward[:, 1], 0.0)
    assert np.allclose(from_toward_frame(toward, rows), outs)


def test_the_spiral_slides_in_then_circles_inwards_around_the_perceived_slot():
    cfg = SearchConfig(strategy="spiral")
    far = np.array([0.02, 0.0])
    assert np.allclose(spiral_lead(far, cfg), [-cfg.slide_step_m, 0.0])  # outside: the slide
    near = np.array([0.003, 0.0])
    lead = spiral_lead(near, cfg)
    assert np.linalg.norm(lead) == pytest.approx(cfg.slide_step_m)
    assert lead[1] > abs(lead[0]) > 0 and lead[0] < 0  # mostly round (counter-clockwise), a little in
    # followed in steps of what the pressed hand moves (0.2-1 mm), the spiral never widens and
    # comes within the clearance's capture range of the centre
    for step in (0.2e-3, 0.3e-3, 0.5e-3, 0.8e-3, 1e-3):
        p, radii = np.array([0.0, cfg.spiral_radius_m * 0.99]), []
        for _ in range(60):
            d = spiral_lead(p, cfg)
            if np.linalg.norm(d) < 1e-9:
                break
            p = p + d / np.linalg.norm(d) * min(step, np.linalg.norm(d))
            radii.append(np.linalg.norm(p))
        assert np.all(np.diff(radii) < 1e-6) and min(radii) < 0.00075


def test_the_spiral_is_one_function_of_the_distance_in_the_toward_frame():
    """What a memoryless learner must copy: the same distance from the slot, the same lead in
    the frame towards it, wherever round the slot the piece is."""
    from patchdata.models.features import to_toward_frame

    cfg = SearchConfig(strategy="spiral")
    rows = np.array([_row(touched=1, rel_x=0.003 * np.cos(a), rel_y=0.003 * np.sin(a)) for a in np.linspace(0, 2 * np.pi, 7)])
    toward = to_toward_frame(np.array([search_output(r, cfg) for r in rows]), rows)
    assert np.allclose(toward, toward[0])
    assert abs(toward[0, 1]) > toward[0, 0] > 0
