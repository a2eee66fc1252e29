"""Building blocks shared by the task planners: Cartesian lines and joint paths as waypoints.

* :func:`interpolate_pose` -- interpolation linear in position and slerp in rotation.
* :func:`screw_interpolate` -- the SE(3) geodesic between two poses (constant twist): for two
  poses of a body turning about a fixed axis, such as a door handle, it is exactly the arc
  about that axis.
* :func:`cartesian_line` -- a straight grip-site motion solved by IK point by point, each
  solution seeded with the previous one; fails when IK fails, when the arm would jump
  (a joint change above ``max_jump_rad``) or when the model finds a collision on the way.
* :func:`path_waypoints` -- a joint-space path cut into waypoints no more than a few
  centimetres apart at the grip site, so that the executor's straight Cartesian moves between
  them stay close to the planned joint-space motion.

Usage::

    pts = cartesian_line(world, q0, world.grip_pose(q0), goal_pose, step_m=0.02, rng=rng)
    pts[-1].q, pts[-1].pose
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from patchdata.geometry import Pose
from patchdata.planning.ik import IKConfig, solve_ik
from patchdata.planning.plan import NoPlanError
from patchdata.planning.rrt import edge_free, interpolate
from patchdata.planning.world_model import WorldModel
from patchdata.rotations import angle_between


@dataclass(frozen=True)
class PathPoint:
    """A configuration and the grip-site pose it reaches."""

    q: np.ndarray
    pose: Pose


def interpolate_pose(a: Pose, b: Pose, t: float) -> Pose:
    """The pose a fraction ``t`` of the way from ``a`` to ``b`` in SE(3)."""
    slerp = Slerp([0.0, 1.0], Rotation.from_quat([a.quat, b.quat]))
    pos = (1.0 - t) * a.position + t * b.position
    return Pose.of(pos, slerp([t])[0].as_quat())


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _v_matrix(omega: np.ndarray) -> np.ndarray:
    theta = float(np.linalg.norm(omega))
    w = _skew(omega)
    if theta < 1e-9:
        return np.eye(3) + 0.5 * w
    return np.eye(3) + (1 - np.cos(theta)) / theta**2 * w + (theta - np.sin(theta)) / theta**3 * (w @ w)


def screw_interpolate(a: Pose, b: Pose, t: float) -> Pose:
    """The pose a fraction ``t`` along the SE(3) geodesic from ``a`` to ``b``.

    The world-frame displacement D = b a^-1 is written as exp(xi) and applied as
    exp(t xi) a: a constant rotation rate about a fixed screw axis.
    """
    rot_d = b.rotation * a.rotation.inv()
    p_d = b.position - rot_d.apply(a.position)
    omega = rot_d.as_rotvec()
    v = np.linalg.solve(_v_matrix(omega), p_d)
    rot_t = Rotation.from_rotvec(t * omega)
    p_t = _v_matrix(t * omega) @ (t * v)
    return Pose.of(rot_t.apply(a.position) + p_t, (rot_t * a.rotation).as_quat())


def cartesian_line(
    world: WorldModel,
    q_start: np.ndarray,
    start: Pose,
    goal: Pose,
    step_m: float,
    rng: np.random.Generator,
    ik: IKConfig | None = None,
    q_ref: np.ndarray | None = None,
    in_collision: Callable[[np.ndarray], bool] | None = None,
    resolution_rad: float = 0.015,
    max_jump_rad: float = 0.35,
    step_rad: float = 0.2,
    name: str = "line",
    interp: Callable[[Pose, Pose, float], Pose] = interpolate_pose,
) -> list[PathPoint]:
    """Points along the line from ``start`` to ``goal`` (start excluded).

    The line is straight with the default ``interp``; :func:`screw_interpolate` makes it the
    SE(3) geodesic. ``in_collision`` (default: the world's own test) is checked along every
    joint segment; pass ``lambda q: False`` to skip it.
    """
    ik_cfg = IKConfig(restarts=2, restart_noise_rad=0.05) if ik is None else ik
    collide = world.in_collision if in_collision is None else in_collision
    dist = float(np.linalg.norm(goal.position - start.position))
    angle = angle_between(start.quat, goal.quat)
    n = max(1, int(np.ceil(max(dist / step_m, angle / step_rad))))
    out: list[PathPoint] = []
    q_prev = np.asarray(q_start, dtype=float)
    for i in range(1, n + 1):
        pose = interp(start, goal, i / n)
        q = solve_ik(world, pose, q_prev, rng, ik_cfg, q_ref=q_ref)
        if q is None:
            raise NoPlanError("ik_failed", f"{name}: no inverse kinematics solution at {np.round(pose.position, 3).tolist()}")
        if np.max(np.abs(q - q_prev)) > max_jump_rad:
            raise NoPlanError("ik_discontinuous", f"{name}: the arm would jump between line points")
        if not edge_free(q_prev, q, collide, resolution_rad):
            raise NoPlanError("line_blocked", f"{name}: the straight motion collides in the model near {np.round(pose.position, 3).tolist()}")
        out.append(PathPoint(q, pose))
        q_prev = q
    return out


def path_waypoints(
    world: WorldModel, path: list[np.ndarray], spacing_m: float = 0.03, rotation_rad: float = 0.25, resolution_rad: float = 0.02
) -> list[PathPoint]:
    """Waypoints along a joint path (its start excluded, its end included)."""
    fine = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        fine.extend(interpolate(a, b, resolution_rad)[1:])
    out: list[PathPoint] = []
    last = world.grip_pose(fine[0])
    previous: PathPoint | None = None
    for q in fine[1:]:
        pose = world.grip_pose(q)
        moved = np.linalg.norm(pose.position - last.position)
        turned = angle_between(last.quat, pose.quat)
        if (moved > spacing_m or turned > rotation_rad) and previous is not None:
            out.append(previous)
            last = previous.pose
        previous = PathPoint(np.array(q), pose)
    if previous is not None:
        out.append(previous)
    return out
