"""Small rigid-body helpers shared by the tasks, perception and planner.

Quaternions are (x, y, z, w), as in scipy and robosuite; MuJoCo's (w, x, y, z) is only
used at the boundary with the simulator (:func:`quat_wxyz`, :func:`quat_xyzw`).

:func:`step_toward` (and :func:`clip_norm` under it) is the one "a step toward a target, at
most so long" of the controllers: the plan executor, the scripted experts, the motion
primitives, the learned controllers and the task's own action clip.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from patchdata.rotations import angle_between


def clip_norm(vector: np.ndarray, max_norm: float) -> np.ndarray:
    """``vector`` scaled down to length ``max_norm`` where it is longer (as it is otherwise)."""
    norm = np.linalg.norm(vector)
    return vector * (max_norm / norm) if norm > max_norm else vector


def step_toward(target: np.ndarray, current: np.ndarray, max_step: float) -> np.ndarray:
    """The translation from ``current`` toward ``target``: all of it, or ``max_step`` of it."""
    return clip_norm(np.asarray(target, dtype=float) - current, max_step)


def quat_xyzw(wxyz: np.ndarray) -> np.ndarray:
    """Convert a MuJoCo (w, x, y, z) quaternion to (x, y, z, w)."""
    w, x, y, z = np.asarray(wxyz, dtype=float)
    return np.array([x, y, z, w])


def quat_wxyz(xyzw: np.ndarray) -> np.ndarray:
    """Convert an (x, y, z, w) quaternion to MuJoCo's (w, x, y, z)."""
    x, y, z, w = np.asarray(xyzw, dtype=float)
    return np.array([w, x, y, z])


def yaw_quat(yaw: float) -> np.ndarray:
    """Quaternion (x, y, z, w) of a rotation by ``yaw`` radians about world z."""
    return Rotation.from_euler("z", yaw).as_quat()


def quat_yaw(quat: np.ndarray) -> float:
    """Heading (rotation about world z) of an (x, y, z, w) quaternion, in radians."""
    return float(Rotation.from_quat(quat).as_euler("ZYX")[0])


def quat_angle(q1: np.ndarray, q2: np.ndarray) -> float:
    """Angle in radians of the rotation between two (x, y, z, w) quaternions."""
    return angle_between(q1, q2)


def quat_distance(q1: np.ndarray, q2: np.ndarray) -> float:
    """Quaternion distance 1 - |<q1, q2>| in [0, 1] (0 for equal rotations)."""
    a = np.asarray(q1, dtype=float)
    b = np.asarray(q2, dtype=float)
    return float(1.0 - abs(np.dot(a / np.linalg.norm(a), b / np.linalg.norm(b))))


def tilt_angle(quat: np.ndarray) -> float:
    """Angle in radians between a body's z axis and world z."""
    z_axis = Rotation.from_quat(quat).apply([0.0, 0.0, 1.0])
    return float(np.arccos(np.clip(z_axis[2], -1.0, 1.0)))


@dataclass(frozen=True)
class Pose:
    """A position (metres, world frame) and an (x, y, z, w) orientation."""

    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    @classmethod
    def of(cls, pos: np.ndarray, quat: np.ndarray | None = None) -> "Pose":
        """Build a pose from arrays."""
        q = (0.0, 0.0, 0.0, 1.0) if quat is None else tuple(np.asarray(quat, dtype=float).tolist())
        return cls(tuple(np.asarray(pos, dtype=float).tolist()), q)  # type: ignore[arg-type]

    @property
    def position(self) -> np.ndarray:
        """The position as an array."""
        return np.array(self.pos)

    @functools.cached_property
    def rotation(self) -> Rotation:
        """The orientation as a scipy rotation (built once per pose; treat it as read-only)."""
        return Rotation.from_quat(self.quat)

    @property
    def yaw(self) -> float:
        """Heading about world z, in radians."""
        return quat_yaw(np.array(self.quat))

    def transform(self, points: np.ndarray) -> np.ndarray:
        """Map points from this pose's frame to the world frame."""
        return self.rotation.apply(np.atleast_2d(points)) + self.position

    def as_dict(self) -> dict[str, list[float]]:
        """JSON-ready form."""
        return {"pos": [round(v, 6) for v in self.pos], "quat": [round(v, 6) for v in self.quat]}
