"""Feature definitions: frames, yaw encoding, tilt, registry."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from patchdata.models.features import (
    DOWN_MATRIX,
    FEATURE_SETS,
    failure_map_features,
    grip_yaw,
    skill_input_columns,
    skill_inputs,
    tilt,
    to_target_frame,
    wrap_half_turn,
)


def down(yaw: float) -> np.ndarray:
    return (Rotation.from_euler("z", yaw) * Rotation.from_matrix(DOWN_MATRIX)).as_quat()


def test_down_matrix_is_the_tasks_one():
    from patchdata.tasks.base import DOWN_MATRIX as TASK_DOWN
    from patchdata.tasks.base import down_quat
    from patchdata.tasks.base import grip_yaw as task_grip_yaw

    assert np.array_equal(DOWN_MATRIX, TASK_DOWN)
    q = down_quat(0.4)
    assert grip_yaw(q)[0] == pytest.approx(task_grip_yaw(q))


def test_yaw_and_tilt_of_downward_grips():
    yaws = np.array([-1.2, 0.0, 0.3, 1.5])
    q = np.stack([down(y) for y in yaws])
    assert np.allclose(grip_yaw(q), yaws)
    assert np.allclose(tilt(q), 0.0, atol=1e-7)
    tilted = (Rotation.from_euler("x", 0.2) * Rotation.from_quat(down(0.0))).as_quat()
    assert tilt(tilted)[0] == pytest.approx(0.2)
    # q and -q: the same rotation, the same features
    assert np.allclose(grip_yaw(-q), yaws)


def test_yaw_encoding_is_half_turn_periodic_and_continuous():
    pos = np.zeros((3, 3))
    q = np.stack([down(0.1), down(0.1 + np.pi), down(np.pi - 1e-4)])
    X = failure_map_features("absolute", pos=pos, quat=q, contact=np.zeros(3))
    cols = FEATURE_SETS["absolute"].columns
    yaw_cols = [cols.index("yaw_c2"), cols.index("yaw_s2")]
    assert np.allclose(X[0, yaw_cols], X[1, yaw_cols])
    # just below +pi is next to 0, not a cliff away
    assert np.allclose(X[2, yaw_cols], [1.0, 0.0], atol=1e-3)
    assert np.allclose(wrap_half_turn([np.pi / 2, -np.pi / 2, 0.1 + np.pi]), [-np.pi / 2, -np.pi / 2, 0.1])


def test_relative_frame_puts_the_target_at_the_origin():
    target = np.array([[0.5, -0.1, 0.8]])
    yaw = np.array([np.pi / 2])
    above = target + [[0.0, 0.0, 0.05]]
    beside = target + [[0.0, 0.02, 0.0]]  # world +y is the target frame's +x after a quarter turn
    q = np.stack([down(np.pi / 2 + 0.1)] * 2)
    X = failure_map_features(
        "relative", pos=np.vstack([above, beside]), quat=q, contact=[0, 1], target_pos=np.repeat(target, 2, 0), target_yaw=np.repeat(yaw, 2)
    )
    cols = FEATURE_SETS["relative"].columns
    assert np.allclose(X[0, :3], [0.0, 0.0, 0.05])
    assert np.allclose(X[1, :3], [0.02, 0.0, 0.0])
    assert np.allclose(X[:, cols.index("rel_yaw_s2")], np.sin(0.2))
    assert list(X[:, cols.index("contact")]) == [0.0, 1.0]
    assert np.allclose(to_target_frame([[1.0, 0.0, 0.0]], [np.pi / 2]), [[0.0, -1.0, 0.0]])


def test_action_variants_and_registry():
    n = 4
    rng = np.random.default_rng(0)
    pos = rng.normal(size=(n, 3))
    q = np.stack([down(0.2)] * n)
    action = np.column_stack([np.tile([0.01, 0.0, -0.02], (n, 1)), np.stack([down(0.3)] * n), np.ones(n)])
    for name, fs in FEATURE_SETS.items():
        X = failure_map_features(name, pos=pos, quat=q, contact=np.zeros(n), action=action, target_pos=np.zeros((n, 3)), target_yaw=np.zeros(n))
        assert X.shape == (n, len(fs.columns)), name
        assert np.isfinite(X).all()
    X = failure_map_features("absolute+action", pos=pos, quat=q, contact=np.zeros(n), action=action)
    cols = FEATURE_SETS["absolute+action"].columns
    assert np.allclose(X[:, cols.index("act_dyaw")], 0.1)
    assert np.allclose(X[:, cols.index("act_dz")], -0.02)
    with pytest.raises(ValueError, match="needs the action"):
        failure_map_features("absolute+action", pos=pos, quat=q, contact=np.zeros(n))
    with pytest.raises(ValueError, match="target"):
        failure_map_features("relative", pos=pos, quat=q, contact=np.zeros(n))
    with pytest.raises(ValueError, match="unknown feature set"):
        failure_map_features("nope", pos=pos, quat=q, contact=np.zeros(n))


def test_skill_inputs_world_and_relative():
    z = np.arange(10.0).reshape(2, 5)
    pos = np.array([[0.1, 0.2, 0.9], [0.1, 0.2, 0.9]])
    q = np.stack([down(0.0), down(0.0)])
    world = skill_inputs(z, pos, q)
    rel = skill_inputs(z, pos, q, frame="relative", target_pos=pos, target_yaw=np.zeros(2))
    assert world.shape == rel.shape == (2, len(skill_input_columns(5)))
    assert np.array_equal(world[:, :5], z)
    assert np.allclose(world[:, 5:8], pos) and np.allclose(rel[:, 5:8], 0.0)
    assert skill_input_columns(2, "relative")[:3] == ("z0", "z1", "rel_x")


def test_skill_targets_round_trip_to_the_world_action():
    """Translation in the target's frame, grip-yaw change and gripper give back the commanded
    world action (a downward orientation: the expert's commands)."""
    from patchdata.models.features import skill_action, skill_targets

    rng = np.random.default_rng(3)
    n = 20
    current = (
        Rotation.from_euler("z", rng.uniform(-3, 3, (n, 1))) * Rotation.from_euler("x", rng.normal(0, 0.02, (n, 1))) * Rotation.from_matrix(DOWN_MATRIX)
    ).as_quat()
    commanded = (Rotation.from_euler("z", (grip_yaw(current) + rng.uniform(-0.3, 0.3, n))[:, None]) * Rotation.from_matrix(DOWN_MATRIX)).as_quat()
    action = np.column_stack([rng.normal(0, 0.005, (n, 3)), commanded, rng.choice([-1.0, 1.0], n)])
    target_yaw = rng.uniform(-np.pi, np.pi, n)
    for frame in ("world", "relative"):
        out = skill_targets(action, current, frame, target_yaw)
        assert out.shape == (n, 5)
        back = skill_action(out, current, frame, target_yaw)
        np.testing.assert_allclose(back[:, :3], action[:, :3], atol=1e-12)
        np.testing.assert_allclose(np.abs(np.sum(back[:, 3:7] * commanded, axis=1)), 1.0, atol=1e-9)
        np.testing.assert_array_equal(back[:, 7], action[:, 7])


def test_relative_skill_targets_are_the_same_at_every_slot():
    """The same motion into two slots turned differently: different world actions, one target."""
    from patchdata.models.features import skill_targets

    into_slot = np.array([0.004, 0.0, -0.001])  # along the slot's own x
    rows = []
    for yaw in (0.3, 2.1):
        world = Rotation.from_euler("z", yaw).apply(into_slot)
        q = (Rotation.from_euler("z", yaw) * Rotation.from_matrix(DOWN_MATRIX)).as_quat()
        rows.append(skill_targets(np.concatenate([world, q, [1.0]])[None], q[None], "relative", np.array([yaw]))[0])
    np.testing.assert_allclose(rows[0], rows[1], atol=1e-12)
    np.testing.assert_allclose(rows[0][:3], into_slot, atol=1e-12)
