"""The fast single-rotation helpers give scipy's public results bit for bit."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from patchdata import rotations


def _quats(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    q[: n // 4, :3] *= 1e-9  # near identity
    q[n // 4 : n // 2, 3] *= 1e-9  # near half turns
    return q * rng.uniform(0.5, 2.0, size=(n, 1))  # not unit length


def test_matrix_to_quat_is_scipys():
    for m in Rotation.from_quat(_quats(400, 0)).as_matrix():
        m = m + np.random.default_rng(1).normal(0, 1e-9, (3, 3))  # as a simulator's matrix: nearly orthogonal
        assert np.array_equal(rotations.matrix_to_quat(m), Rotation.from_matrix(m).as_quat())


def test_relative_rotvec_rotvec_and_angle_are_scipys():
    for a, b in zip(_quats(400, 2), _quats(400, 3)):
        assert np.array_equal(rotations.relative_rotvec(a, b), (Rotation.from_quat(a) * Rotation.from_quat(b).inv()).as_rotvec())
        assert rotations.angle_between(a, b) == float((Rotation.from_quat(a).inv() * Rotation.from_quat(b)).magnitude())
        assert np.array_equal(rotations.rotvec(a), Rotation.from_quat(a).as_rotvec())
        assert rotations.angle_between(a, a) == float((Rotation.from_quat(a).inv() * Rotation.from_quat(a)).magnitude())
    t = tuple(float(v) for v in _quats(1, 4)[0])  # Pose keeps its quaternion as a tuple
    assert np.array_equal(rotations.relative_rotvec(t, t), (Rotation.from_quat(t) * Rotation.from_quat(t).inv()).as_rotvec())


def test_matrices_scipy_orthogonalises_take_its_own_path():
    rng = np.random.default_rng(5)
    for m in Rotation.from_quat(_quats(100, 6)).as_matrix():
        skewed = m + rng.normal(0, 1e-4, (3, 3))  # far from orthogonal: scipy projects it first
        assert np.array_equal(rotations.matrix_to_quat(skewed), Rotation.from_matrix(skewed).as_quat())
