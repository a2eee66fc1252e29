"""Simulated perception: error statistics match the configuration; contact thresholding."""

from __future__ import annotations

import math

import numpy as np
import pytest

from patchdata.geometry import Pose
from patchdata.motion import move_to
from patchdata.perception import ContactSensor, ErrorModel, PerceptionConfig, TagPoseEstimator
from patchdata.tasks.base import down_quat


def _errors(config: PerceptionConfig, key: str, n: int = 4000) -> tuple[np.ndarray, np.ndarray]:
    truth = Pose.of([0.1, -0.2, 0.82], [0, 0, 0, 1])
    offsets, yaws = [], []
    for episode in range(n):
        est = TagPoseEstimator(config, (42, episode))
        est.new_episode([key])
        p = est.estimate(key, truth, reading=episode % 7)
        offsets.append(p.position - truth.position)
        yaws.append(p.yaw - truth.yaw)
    return np.array(offsets), np.array(yaws)


@pytest.mark.parametrize("key", ["slot/circle", "piece/square", "obstacle/box", "handle/door"])
def test_error_statistics_match_configuration(key):
    config = PerceptionConfig()
    model = config.model_for(key)
    offsets, yaws = _errors(config, key)
    jitter = config.jitter_std_m
    expected_xy = math.hypot(model.xy_std_m, jitter)
    expected_z = math.hypot(model.z_std_m, jitter)
    assert np.std(offsets[:, 0]) == pytest.approx(expected_xy, rel=0.06)
    assert np.std(offsets[:, 1]) == pytest.approx(expected_xy, rel=0.06)
    assert np.std(offsets[:, 2]) == pytest.approx(expected_z, rel=0.06)
    assert abs(np.mean(offsets[:, 0])) < 3 * expected_xy / math.sqrt(len(offsets))
    assert np.degrees(np.std(yaws)) == pytest.approx(model.yaw_std_deg, rel=0.06)


def test_default_slot_error_is_about_one_centimetre():
    offsets, _ = _errors(PerceptionConfig(), "slot/rectangle")
    rms_horizontal = math.sqrt(np.mean(offsets[:, 0] ** 2 + offsets[:, 1] ** 2))
    assert 0.008 <= rms_horizontal <= 0.012
    assert PerceptionConfig().slot.horizontal_rms_m == pytest.approx(0.0099, abs=5e-4)


def test_error_is_systematic_within_an_episode():
    config = PerceptionConfig(slot=ErrorModel(0.01, 0.0, 0.0), jitter_std_m=0.0)
    est = TagPoseEstimator(config, (0, 0))
    est.new_episode(["slot/circle"])
    truth = Pose.of([0.0, 0.0, 0.8])
    a = est.estimate("slot/circle", truth, reading=0)
    b = est.estimate("slot/circle", truth, reading=40)
    assert a.pos == b.pos
    other = TagPoseEstimator(config, (0, 1))
    other.new_episode(["slot/circle"])
    assert other.estimate("slot/circle", truth).pos != a.pos


def test_readings_do_not_depend_on_how_often_one_observes():
    config = PerceptionConfig()
    truth = Pose.of([0.1, 0.0, 0.8])
    keys = ["piece/circle", "slot/circle"]
    often, rarely = TagPoseEstimator(config, (5, 3)), TagPoseEstimator(config, (5, 3))
    often.new_episode(keys)
    rarely.new_episode(keys)
    for step in range(1200):  # crosses jitter blocks
        for key in keys:
            often.estimate(key, truth, reading=step)
    for step in (0, 511, 512, 1199):
        assert often.estimate("slot/circle", truth, step).pos == rarely.estimate("slot/circle", truth, step).pos
    assert often.estimate("slot/circle", truth, 1).pos != often.estimate("slot/circle", truth, 2).pos


def test_exact_perception_has_no_error():
    est = TagPoseEstimator(PerceptionConfig.exact(), (0, 0))
    truth = Pose.of([0.3, 0.1, 0.9], [0, 0, 0.3826834, 0.9238795])
    est.new_episode(["piece/circle"])
    p = est.estimate("piece/circle", truth)
    np.testing.assert_allclose(p.position, truth.position)
    assert abs(p.yaw - truth.yaw) < 1e-9


def test_unknown_object_kind_is_rejected():
    with pytest.raises(KeyError, match="no perception error model"):
        PerceptionConfig().model_for("lamp/desk")


def test_contact_sensor_threshold_and_baseline():
    sensor = ContactSensor(threshold_n=4.5)
    hand_weight = np.array([0.0, 0.0, -7.0])
    sensor.calibrate(hand_weight)
    assert not sensor.in_contact(hand_weight + [0.0, 0.0, -3.0])
    assert sensor.in_contact(hand_weight + [0.0, 3.5, 3.5])


def test_free_space_motion_reads_no_contact_and_pressing_the_board_does(insertion_task):
    task = insertion_task
    obs = task.reset(trial=0, seed=0)
    assert not obs.contact
    readings = []
    start = obs.eef_pos
    # fast free-space moves: 3 cm per step, the largest an action may ask for
    for target in (start + [0.12, 0.1, 0.0], start + [0.0, -0.1, -0.08], start):
        move_to(task, target, down_quat(0.0), -1.0, step_m=0.03, max_steps=40, on_step=lambda a, o: readings.append(o))
    assert readings and not any(o.contact for o in readings)
    assert max(np.linalg.norm(o.force) for o in readings) < task.config.perception.contact_threshold_n
    # press the closed fingers down on a filled cell of the board
    from patchdata.tasks import board

    cell = board.cell_center("heart")
    surface = 0.8 + board.BOARD_HEIGHT
    move_to(task, [cell[0], cell[1], surface + 0.05], down_quat(0.0), 1.0, max_steps=80)
    pressed = []
    move_to(task, [cell[0], cell[1], surface - 0.03], down_quat(0.0), 1.0, step_m=0.005, max_steps=60, on_step=lambda a, o: pressed.append(o))
    assert any(o.contact for o in pressed)


def test_close_range_error_grows_with_distance_and_needs_the_tag_in_view():
    from patchdata.geometry import Pose
    from patchdata.perception import CloseRangeConfig, CloseRangeTagEstimator

    tag = Pose.of(np.array([0.0, 0.0, 0.8]))
    down = np.array([0.0, 0.0, -1.0])

    def error(height: float) -> float:
        est = CloseRangeTagEstimator(CloseRangeConfig(), seed=(3, 1))
        reading = est.estimate("slot/circle", tag, np.array([0.0, 0.04, 0.8 + height]), down, np.array([0.0, 0.04]))
        return float(np.linalg.norm(reading.position[:2] - tag.position[:2]))

    near, far = error(0.08), error(0.16)
    ratio = math.hypot(0.04, 0.16) / math.hypot(0.04, 0.08)  # camera-to-tag distances
    assert near > 0 and far == pytest.approx(ratio * near, rel=1e-6)
    est = CloseRangeTagEstimator(CloseRangeConfig(), seed=(3, 1))
    assert est.estimate("slot/circle", tag, np.array([0.0, 0.0, 1.2]), down, np.array([0.5, 0.5])) is None  # out of range
    assert est.estimate("slot/circle", tag, np.array([0.0, 0.2, 0.9]), down, np.array([0.0, 0.2])) is None  # outside the view
    seen = est.estimate("slot/circle", tag, np.array([0.0, 0.04, 0.9]), down, np.array([0.0, 0.04]))
    hidden = est.estimate("slot/circle", tag, np.array([0.0, 0.005, 0.9]), down, np.array([0.0, 0.005]))
    assert seen is not None and hidden is seen  # under the held piece: the last reading stays


def test_the_task_reports_the_hand_cameras_close_readings(insertion_task):
    obs = insertion_task.reset(trial=9, seed=0)
    assert "close/slot/circle" not in obs.objects  # the hand starts far above the board
    assert obs.commanded_pos is not None and np.allclose(obs.commanded_pos, obs.eef_pos)
