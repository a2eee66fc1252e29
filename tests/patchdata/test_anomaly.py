"""The transition model and detector on constructed transitions (no simulator)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from patchdata.anomaly import AnomalyDetector, RobotState, Transition, TransitionModel, fit_k0

DOWN = Rotation.from_euler("x", math.pi).as_quat()


def state(x: float, y: float = 0.0, z: float = 1.0, quat=DOWN, contact: bool = False) -> RobotState:
    return RobotState(np.array([x, y, z]), np.array(quat), contact)


def test_bound_follows_p_unless_z_is_given():
    assert TransitionModel().bound_z == pytest.approx(2.3263, abs=1e-4)  # p = 0.98, two-sided
    assert TransitionModel(p=0.95).bound_z == pytest.approx(1.96, abs=1e-3)
    assert TransitionModel.authors().bound_z == 1.96
    assert TransitionModel(p=0.5, z=3.0).bound_z == 3.0


def test_sigma_grows_with_the_move_above_its_floor():
    model = TransitionModel()
    short = model.sigmas(state(0.0), state(0.004))
    long = model.sigmas(state(0.0), state(0.10))
    assert short[0] == pytest.approx(0.005)  # the floor
    assert long[0] == pytest.approx(0.035)  # k0 * 10 cm
    assert short[1] == pytest.approx(0.01)


def test_inside_the_bound_is_expected_outside_is_unexpected():
    detector = AnomalyDetector(TransitionModel())
    start, expected = state(0.0), state(0.10)  # sigma 3.5 cm, bound 8.1 cm
    inside = detector.label(start, expected, state(0.10 + 0.07))
    outside = detector.label(start, expected, state(0.10 + 0.09))
    assert inside.label == "expected" and inside.reason == "ok"
    assert outside.label == "unexpected" and outside.reason == "position"
    assert outside.error_pos_m == pytest.approx(0.09)
    assert outside.sigma_pos_m == pytest.approx(0.035)


def test_the_authors_bound_is_tighter():
    start, expected, observed = state(0.0), state(0.10), state(0.10 + 0.075)
    assert AnomalyDetector(TransitionModel()).label(start, expected, observed).label == "expected"
    assert AnomalyDetector(TransitionModel.authors()).label(start, expected, observed).label == "unexpected"


def test_rotation_outside_the_bound():
    detector = AnomalyDetector()
    tilted = (Rotation.from_euler("y", 0.6) * Rotation.from_quat(DOWN)).as_quat()
    t = detector.label(state(0.0), state(0.0), state(0.0, quat=tilted))
    assert t.unexpected and t.reason == "rotation"
    assert t.error_rot > t.bound_z * t.sigma_rot


def test_unexpected_contact_and_missing_contact():
    detector = AnomalyDetector()
    hit = detector.label(state(0.0), state(0.01), state(0.01, contact=True))
    missing = detector.label(state(0.0), state(0.01, contact=True), state(0.01, contact=False))
    both_ok = detector.label(state(0.0), state(0.01, contact=True), state(0.012, contact=True))
    assert hit.unexpected and hit.reason == "unexpected_contact"
    assert missing.unexpected and missing.reason == "missing_contact"
    assert not both_ok.unexpected


def test_reasons_combine_and_contact_checks_can_be_off():
    t = AnomalyDetector().label(state(0.0), state(0.01), state(0.2, contact=True))
    assert t.reason == "position+unexpected_contact"
    off = AnomalyDetector(TransitionModel(check_contact=False)).label(state(0.0), state(0.01), state(0.01, contact=True))
    assert not off.unexpected


def test_transition_record_is_json_ready():
    t = AnomalyDetector().label(state(0.0), state(0.05), state(0.051), action=np.arange(8.0), index=3, phase="insert")
    record = json.loads(json.dumps(t.to_dict()))
    assert record["index"] == 3 and record["phase"] == "insert"
    assert set(record) >= {"start", "expected", "observed", "error_pos_m", "sigma_pos_m", "error_rot", "sigma_rot", "label", "reason", "action"}
    assert isinstance(t, Transition)


def test_fit_k0_recovers_the_proportionality_constant():
    rng = np.random.default_rng(0)
    detector = AnomalyDetector()
    transitions = []
    for _ in range(400):
        move = rng.uniform(0.02, 0.2)
        err = abs(rng.normal(0.0, 0.1 * move))  # true k0 = 0.1 for the error distance
        transitions.append(detector.label(state(0.0), state(move), state(move + err)))
    fitted = fit_k0(transitions)
    assert fitted.k0_pos == pytest.approx(0.1, rel=0.1)
    assert fitted.k0_rot == TransitionModel().k0_rot  # no rotations: kept
    assert fitted.sigma_floor_pos_m == TransitionModel().sigma_floor_pos_m


def test_invalid_settings_are_refused():
    with pytest.raises(ValueError, match="p must"):
        TransitionModel(p=1.0)
    with pytest.raises(ValueError, match="z must"):
        TransitionModel(z=0.0)
    with pytest.raises(ValueError, match="k0_pos"):
        TransitionModel(k0_pos=-0.1)
