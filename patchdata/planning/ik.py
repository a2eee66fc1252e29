"""Inverse kinematics of the Panda's grip site on the approximate model.

Damped least squares on the 6-d pose error (position and rotation vector), with a
null-space pull towards a reference configuration (the start configuration, so that
solutions stay close to the posture robosuite's operational-space controller keeps), joint
limits enforced by clipping, and seeded random restarts when an attempt does not converge
(or converges into a collision, when a collision test is given).

Usage::

    from patchdata.planning.ik import IKConfig, solve_ik
    q = solve_ik(world, target_pose, q_seed=world.home, rng=np.random.default_rng(0))
    if q is None: ...  # unreachable within tolerance
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from patchdata import rotations, speed
from patchdata.geometry import Pose
from patchdata.rotations import relative_rotvec
from patchdata.planning.world_model import WorldModel
from patchdata.config import DictConfig


@dataclass(frozen=True)
class IKConfig(DictConfig):
    """Settings of the damped-least-squares solver."""

    max_iterations: int = 200
    damping: float = 0.02
    pos_tol_m: float = 5e-4
    rot_tol_rad: float = 5e-3
    restarts: int = 10
    """Further attempts from perturbed or random seeds after the first from ``q_seed``."""
    max_step_rad: float = 0.25
    """Largest joint change of one iteration."""
    nullspace_gain: float = 0.05
    restart_noise_rad: float = 0.6
    """Standard deviation of the seed perturbation of the first restarts (then uniform)."""
    stall_step_rad: float = 1e-3
    """An attempt ends, unconverged, once no joint moves more than this in an iteration: it has
    settled in a local minimum away from the target (usually against a joint limit), where the
    remaining iterations would only creep. 0 runs every attempt to ``max_iterations``."""


def pose_error(current: Pose, target: Pose) -> tuple[np.ndarray, np.ndarray]:
    """Position error (m) and rotation-vector error (rad), world frame, target minus current."""
    dp = target.position - current.position
    dr = relative_rotvec(target.quat, current.quat)
    return dp, dr


_EYE6 = np.eye(6)


def _norm(v: np.ndarray) -> float:
    """``np.linalg.norm`` of a 1-d float vector, without its dispatch (the same number)."""
    return math.sqrt(v.dot(v))


def _stall_step(cfg: IKConfig) -> float:
    """The joint step below which an attempt ends unconverged (0 with :mod:`patchdata.speed`'s ``ik_stall`` off)."""
    return cfg.stall_step_rad if speed.current().ik_stall else 0.0


def _attempt(world: WorldModel, target: Pose, q: np.ndarray, q_ref: np.ndarray, cfg: IKConfig) -> np.ndarray | None:
    if speed.current().lean_ik and rotations.fast():
        return _attempt_lean(world, target, q, q_ref, cfg)
    lo, hi = world.limits[:, 0], world.limits[:, 1]
    q = np.clip(np.array(q, dtype=float), lo, hi)
    lam2 = cfg.damping**2
    eye_q = np.eye(q.size)
    stall = _stall_step(cfg)
    for _ in range(cfg.max_iterations):
        pose, jac = world.site_jacobian(q)
        dp, dr = pose_error(pose, target)
        if _norm(dp) < cfg.pos_tol_m and _norm(dr) < cfg.rot_tol_rad:
            return q
        err = np.concatenate([dp, dr])
        jjt = jac @ jac.T
        dq = jac.T @ np.linalg.solve(jjt + lam2 * _EYE6, err)
        j_pinv = jac.T @ np.linalg.inv(jjt + 1e-6 * _EYE6)
        dq += (eye_q - j_pinv @ jac) @ (cfg.nullspace_gain * (q_ref - q))
        biggest = np.max(np.abs(dq))
        if biggest > cfg.max_step_rad:
            dq *= cfg.max_step_rad / biggest
        q_next = np.clip(q + dq, lo, hi)
        stalled = np.max(np.abs(q_next - q)) < stall
        q = q_next
        if stalled:
            break
    pose = world.grip_pose(q)
    dp, dr = pose_error(pose, target)
    if np.linalg.norm(dp) < cfg.pos_tol_m and np.linalg.norm(dr) < cfg.rot_tol_rad:
        return q
    return None


def _attempt_lean(world: WorldModel, target: Pose, q: np.ndarray, q_ref: np.ndarray, cfg: IKConfig) -> np.ndarray | None:
    """:func:`_attempt`'s arithmetic in the same order, without its per-iteration overheads:
    the Jacobian written into one buffer, the target's rotation normalised once, numpy's LAPACK
    kernels for the two 6 x 6 systems called directly (what ``solve`` and ``inv`` call after
    checking their arguments, which are always two float64 6 x 6 matrices and a vector here)."""
    from numpy.linalg import _umath_linalg

    lo, hi = world.limits[:, 0], world.limits[:, 1]
    q = np.minimum(np.maximum(np.array(q, dtype=float), lo), hi)  # np.clip's numbers, without its dispatch
    lam2 = cfg.damping**2
    eye_q = np.eye(q.size)
    damped, tiny = lam2 * _EYE6, 1e-6 * _EYE6
    goal_pos, goal_rot = target.position, rotations.normalized(target.quat)
    jac = np.empty((6, q.size))
    stall = _stall_step(cfg)
    for _ in range(cfg.max_iterations):
        pos, quat = world.site_jacobian_into(q, jac)
        dp = goal_pos - pos
        dr = rotations.rotvec_to(goal_rot, quat)
        if _norm(dp) < cfg.pos_tol_m and _norm(dr) < cfg.rot_tol_rad:
            return q
        err = np.concatenate([dp, dr])
        jjt = jac @ jac.T
        dq = jac.T @ _umath_linalg.solve1(jjt + damped, err, signature="dd->d")
        j_pinv = jac.T @ _umath_linalg.inv(jjt + tiny, signature="d->d")
        dq += (eye_q - j_pinv @ jac) @ (cfg.nullspace_gain * (q_ref - q))
        biggest = np.abs(dq).max()
        if biggest > cfg.max_step_rad:
            dq *= cfg.max_step_rad / biggest
        q_next = np.minimum(np.maximum(q + dq, lo), hi)
        stalled = np.abs(q_next - q).max() < stall
        q = q_next
        if stalled:
            break
    pose = world.grip_pose(q)
    dp, dr = pose_error(pose, target)
    if np.linalg.norm(dp) < cfg.pos_tol_m and np.linalg.norm(dr) < cfg.rot_tol_rad:
        return q
    return None


def solve_ik(
    world: WorldModel,
    target: Pose,
    q_seed: np.ndarray,
    rng: np.random.Generator | None = None,
    config: IKConfig | None = None,
    q_ref: np.ndarray | None = None,
    valid: Callable[[np.ndarray], bool] | None = None,
) -> np.ndarray | None:
    """A joint configuration whose grip site reaches ``target`` within tolerance, or None.

    The first attempt starts from ``q_seed``; restarts start from ``q_seed`` perturbed by
    Gaussian noise, then from uniform samples within the joint limits. ``valid`` (for
    instance "collision-free") must hold for a solution to be accepted.
    """
    cfg = config or IKConfig()
    rng = rng if rng is not None else np.random.default_rng(0)
    q_ref = np.asarray(q_seed if q_ref is None else q_ref, dtype=float)
    lo, hi = world.limits[:, 0], world.limits[:, 1]
    for attempt in range(cfg.restarts + 1):
        if attempt == 0:
            seed = np.asarray(q_seed, dtype=float)
        elif attempt <= cfg.restarts // 2:
            seed = np.clip(q_seed + rng.normal(0.0, cfg.restart_noise_rad, q_ref.size), lo, hi)
        else:
            seed = rng.uniform(lo, hi)
        q = _attempt(world, target, seed, q_ref, cfg)
        if q is not None and (valid is None or valid(q)):
            return q
    return None


def ik_error(world: WorldModel, q: np.ndarray, target: Pose) -> tuple[float, float]:
    """Position (m) and rotation (rad) distance of the grip site at ``q`` from ``target``."""
    dp, dr = pose_error(world.grip_pose(q), target)
    return float(np.linalg.norm(dp)), float(np.linalg.norm(dr))


__all__ = ["IKConfig", "ik_error", "pose_error", "solve_ik"]
