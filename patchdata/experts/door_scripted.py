"""A scripted door-opening expert that uses the true state.

It grasps the real, curved lever (square across it, :meth:`DoorOpeningTask.true_grasp_pose`)
and pulls the door along its true arc about the true hinge, from wherever a plan left the
task: from the start state, with the gripper open near the handle, closed on nothing, or
closed on the handle with the door at any angle. Every action is computed from the state the
previous one left (closed loop on the true state), so DART noise on the executed actions is
corrected as it goes.

The demonstration has two segments, marked on every action, as for
:class:`~patchdata.experts.scripted.ScriptedInsertionExpert`:

* ``reset`` -- get to the real handle: open the gripper, back off the door, travel to a
  pre-grasp pose in front of the lever, reach onto it and close the gripper. Empty when the
  hand already holds the lever: the expert then pulls with the grasp it finds.
* ``skill`` -- pull: the commanded grip site leads the hand along the true arc, a few
  degrees ahead of the door's current angle, until the door is open to ``open_angle_rad``;
  then release and back off.

Usage::

    from patchdata.experts.dart import DartNoise
    from patchdata.experts.door_scripted import ScriptedDoorExpert
    noise = DartNoise(0.005, np.random.default_rng(0))
    expert = ScriptedDoorExpert(task)
    for intended, segment in expert.actions():
        task.step(noise.apply(intended))
    task.outcome().outcome      # 'success'
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from patchdata.geometry import Pose, step_toward
from patchdata.tasks.door_opening import (
    LEVER_DIAMETER,
    PLAN_OPEN_ANGLE,
    DoorOpeningTask,
    lever_centerline,
    rotate_about_axis,
)


@dataclass(frozen=True)
class DoorExpertConfig:
    """Settings of the scripted door expert."""

    step_m: float = 0.012
    """Largest translation per action while moving freely."""
    reach_step_m: float = 0.006
    """Translation per action on the last centimetres onto the lever."""
    pregrasp_m: float = 0.10
    """Distance of the pre-grasp pose in front of the grasp, along the approach axis."""
    backoff_m: float = 0.08
    """How far the open hand first backs away from the door when it is near the handle."""
    near_handle_m: float = 0.2
    """Within this of the handle the hand backs off before it travels."""
    holding_m: float = 0.02
    """A closed hand whose grip site is this close to the lever's axis holds the handle."""
    pull_lead_rad: float = math.radians(4.0)
    """How far ahead of the door's current angle the commanded grasp is put along the arc."""
    pull_step_m: float = 0.008
    """Largest translation per action while pulling."""
    open_angle_rad: float = PLAN_OPEN_ANGLE
    """The door is pulled open to this angle (the planner's target: 40 degrees)."""
    stall_steps: int = 40
    stall_rad: float = math.radians(0.2)
    """The pull gives up when the door turned less than this over ``stall_steps``."""
    gripper_steps: int = 15
    retreat_m: float = 0.06
    max_steps: int = 900

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return asdict(self)


def _compose(a: Pose, b: Pose) -> Pose:
    return Pose.of(a.position + a.rotation.apply(b.position), (a.rotation * b.rotation).as_quat())


def _relative(a: Pose, b: Pose) -> Pose:
    """``b`` expressed in ``a``'s frame."""
    inv = a.rotation.inv()
    return Pose.of(inv.apply(b.position - a.position), (inv * b.rotation).as_quat())


class ScriptedDoorExpert:
    """Finishes a door-opening trial from the current state, using the true state."""

    def __init__(self, task: DoorOpeningTask, config: DoorExpertConfig | None = None) -> None:
        self.task = task
        self.config = config or DoorExpertConfig()
        self.steps = 0

    # -- true-state helpers -------------------------------------------------------------
    def lever_distance(self) -> float:
        """Distance of the grip site from the true lever's axis (metres)."""
        points = self.task.handle_pose().transform(lever_centerline())
        eef = self.task.eef_pose().position
        a, b = points[:-1], points[1:]
        ab = b - a
        t = np.clip(np.einsum("ij,ij->i", eef - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
        closest = a + t[:, None] * ab
        return float(np.min(np.linalg.norm(closest - eef, axis=1)))

    def holding(self) -> bool:
        """Whether the fingers are closed on the lever."""
        width = self.task.gripper_width()
        return 0.5 * LEVER_DIAMETER < width < 2.5 * LEVER_DIAMETER and self.lever_distance() < self.config.holding_m

    def grasp_pose(self) -> Pose:
        """The grasp on the real lever at the door's current angle; of the two symmetric
        finger rolls, the one nearer the hand's current orientation."""
        grasp = self.task.true_grasp_pose()
        flipped = Pose.of(grasp.position, (grasp.rotation * Rotation.from_euler("z", math.pi)).as_quat())
        here = self.task.eef_pose().rotation
        turn = lambda p: (here.inv() * p.rotation).magnitude()  # noqa: E731
        return flipped if turn(flipped) + math.radians(20.0) < turn(grasp) else grasp

    def _pregrasp(self, grasp: Pose) -> Pose:
        return Pose.of(grasp.position - self.config.pregrasp_m * grasp.rotation.apply([0.0, 0.0, 1.0]), grasp.quat)

    # -- action generation --------------------------------------------------------------
    def _toward(self, target: np.ndarray, quat: np.ndarray, gripper: float, step: float) -> np.ndarray:
        return np.concatenate([step_toward(target, self.task.commanded_position(), step), quat, [gripper]])

    def _travel(self, goal: Pose, gripper: float, step: float, tol: float = 0.005, limit: int = 200, settle: int = 15):
        """Walk the setpoint to ``goal``, turning the hand with the distance covered; done
        when the hand is within ``tol`` or has had ``settle`` steps at a setpoint already there."""
        start = self.task.eef_pose()
        slerp = Slerp([0.0, 1.0], Rotation.concatenate([start.rotation, goal.rotation]))
        total = max(float(np.linalg.norm(goal.position - start.position)), 1e-6)
        waited = 0
        for _ in range(limit):
            here = self.task.eef_pose()
            if np.linalg.norm(here.position - goal.position) <= tol and (here.rotation.inv() * goal.rotation).magnitude() < 0.05:
                return
            if waited >= settle:
                return
            # within DART noise of the goal (5 mm a step on each axis, corrected by the next action)
            if np.linalg.norm(self.task.commanded_position() - goal.position) < 0.01:
                waited += 1
            covered = 1.0 - float(np.linalg.norm(goal.position - self.task.commanded_position())) / total
            quat = slerp([float(np.clip(covered + 0.15, 0.0, 1.0))])[0].as_quat()
            yield self._toward(goal.position, quat, gripper, step)

    def _hold(self, gripper: float, n: int, quat: np.ndarray | None = None):
        for _ in range(n):
            q = np.array(self.task.eef_pose().quat) if quat is None else quat
            yield np.concatenate([np.zeros(3), q, [gripper]])

    def _segment_reset(self):
        cfg = self.config
        if self.holding() or self.task.hinge_angle() >= cfg.open_angle_rad:
            return
        yield from self._hold(-1.0, cfg.gripper_steps)
        here = self.task.eef_pose()
        if np.linalg.norm(here.position - self.task.handle_pose().position) < cfg.near_handle_m:
            back = here.position - cfg.backoff_m * here.rotation.apply([0.0, 0.0, 1.0])
            yield from self._travel(Pose.of(back, here.quat), -1.0, cfg.step_m, tol=0.01, limit=60)
        grasp = self.grasp_pose()
        yield from self._travel(self._pregrasp(grasp), -1.0, cfg.step_m, limit=250)
        grasp = self.grasp_pose()  # the door may have been nudged: aim at where the lever is now
        yield from self._travel(grasp, -1.0, cfg.reach_step_m, tol=0.003, limit=80)
        yield from self._hold(1.0, cfg.gripper_steps, np.array(grasp.quat))

    def _segment_skill(self):
        cfg = self.config
        task = self.task
        if self.holding():
            grip_in_handle = _relative(task.handle_pose(), task.eef_pose())
            history: list[float] = []
            while task.hinge_angle() < cfg.open_angle_rad:
                history.append(task.hinge_angle())
                if len(history) > cfg.stall_steps and history[-1] - history[-1 - cfg.stall_steps] < cfg.stall_rad:
                    break
                point, axis = task.hinge_axis()
                ahead = min(cfg.pull_lead_rad, cfg.open_angle_rad + math.radians(2.0) - task.hinge_angle())
                target = _compose(rotate_about_axis(task.handle_pose(), point, axis, ahead), grip_in_handle)
                yield self._toward(target.position, np.array(target.quat), 1.0, cfg.pull_step_m)
            yield from self._hold(1.0, 5)
        quat = np.array(task.eef_pose().quat)
        yield from self._hold(-1.0, cfg.gripper_steps, quat)
        here = task.eef_pose()
        back = here.position - cfg.retreat_m * here.rotation.apply([0.0, 0.0, 1.0])
        yield from self._travel(Pose.of(back, here.quat), -1.0, cfg.step_m, tol=0.01, limit=40)

    def actions(self) -> Iterator[tuple[np.ndarray, str]]:
        """Yield (intended action, segment) until the demonstration is done.

        Each action is computed from the state left by the previous one, so the caller
        must step the task with it (noisy or not) before asking for the next.
        """
        for segment, gen in (("reset", self._segment_reset()), ("skill", self._segment_skill())):
            for action in gen:
                if self.steps >= self.config.max_steps:
                    return
                self.steps += 1
                yield action, segment
