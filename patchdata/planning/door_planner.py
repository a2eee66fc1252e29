"""The model-based planner for ``door-opening`` (paper section IV-B, door task).

The approximate scene holds the table and the door as the task's planner model describes it
(:func:`patchdata.tasks.door_opening.planner_handle_model`): the panel and a plain
rectangular bar handle on a square neck, all placed from the perceived handle frame. The
curved, decorative lever of the true door is unknown to the planner.

The plan:

1. ``approach`` -- bidirectional RRT from the start configuration to a pre-grasp pose
   ``pregrasp_m`` in front of the bar, along the grasp's approach axis,
2. ``reach``    -- straight onto the bar,
3. ``grasp``    -- close the gripper,
4. ``turn``     -- the SE(3) interpolation between the grasp pose and the grasp pose with the
   door open by the model's ``open_angle`` (a screw motion about the hinge the model implies);
   every step is checked with the door turned by the same fraction,
5. ``release`` and ``retreat`` -- open the gripper and back off along the approach axis (half
   as far, or straight up, where the open door leaves the hand at the edge of the arm's
   workspace; the door counts as open either way).

Grasps: the bar grasp and the same grasp turned half a turn about the approach axis (the
gripper is symmetric); the one with the smaller |q_0 - q_{n+1}| that has a collision-free plan
is chosen.

Predicted contact follows the paper's rule (contact where s_{t+1} would penetrate an
object): the pads pinch the bar and the door turns with the hand, so no waypoint penetrates
anything and no contact is predicted. The task pulls with a compliant arm while the gripper
holds, and the wrist then stays below the contact threshold during the turn
(docs/tasks-door.md has the forces before and after).

Usage::

    from patchdata.planning.door_planner import DoorPlanner
    obs = task.reset(trial=0, seed=0)
    plan = DoorPlanner().plan(obs)
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from patchdata.config import DictConfig
from patchdata.geometry import Pose
from patchdata.planning.ik import IKConfig, solve_ik
from patchdata.planning.plan import NoPlanError, Plan, PlanBuilder
from patchdata.planning.rrt import RRTConfig, birrt, interpolate
from patchdata.planning.segments import cartesian_line, path_waypoints, screw_interpolate
from patchdata.planning.world_model import ObjectModel, Scene, Shape, WorldModel
from patchdata.tasks.base import Observation, TABLE_HALF_SIZE, TABLE_TOP_Z


@dataclass(frozen=True)
class DoorPlannerConfig(DictConfig):
    """Settings of the door planner."""

    rrt: RRTConfig = field(default_factory=RRTConfig)
    ik: IKConfig = field(default_factory=IKConfig)
    pregrasp_m: float = 0.08
    line_step_m: float = 0.02
    turn_step_m: float = 0.02
    """Arc length of the handle between two turn waypoints."""
    open_angle_rad: float | None = None
    """How far the plan opens the door; None: the model's ``open_angle``."""
    retreat_m: float = 0.06
    waypoint_spacing_m: float = 0.03
    waypoint_rotation_rad: float = 0.25
    fast_step_m: float = 0.015
    slow_step_m: float = 0.008
    resolution_rad: float = 0.015


def door_scene(handle: Pose, model) -> Scene:
    """Table plus the model's door (panel, neck, bar) as one object in the handle frame."""
    parts = (
        Shape.box("panel", model.panel_half_size, model.panel_in_handle),
        Shape.box("neck", model.neck_half_size, model.neck_in_handle),
        Shape.box("bar", model.bar_half_size, model.bar_in_handle),
    )
    table = Shape.box("table", TABLE_HALF_SIZE, Pose.of([0.0, 0.0, TABLE_TOP_Z - TABLE_HALF_SIZE[2]]))
    return Scene(static=(table,), objects=(ObjectModel("door", handle, parts),))


class DoorPlanner:
    """Plans door opening on the approximate model built from the perceived handle."""

    task_id = "door-opening"

    def __init__(self, config: DoorPlannerConfig | None = None, seed: int = 0) -> None:
        self.config = config or DoorPlannerConfig()
        self.seed = seed

    def plan(self, obs: Observation, goal: Pose | None = None) -> Plan:
        """A plan from the observed state to an opened door (or to the grip-site pose
        ``goal``: a free motion there, e.g. a sample of a skill's initiation set), or
        :class:`NoPlanError`."""
        from patchdata.tasks.door_opening import planner_handle_model

        if goal is not None:
            return self._plan_to(obs, goal)
        t0 = time.perf_counter()
        cfg = self.config
        if "handle/door" not in obs.objects:
            raise NoPlanError("not_perceived", f"perception reports no handle/door, only {sorted(obs.objects)}")
        model = planner_handle_model()
        handle = obs.objects["handle/door"]
        world = WorldModel(door_scene(handle, model))
        rng = np.random.default_rng(self.seed)
        q0 = np.asarray(obs.joint_pos, dtype=float)
        if world.in_collision(q0):
            raise NoPlanError("start_in_collision", "the start configuration collides in the model")
        start = world.grip_pose(q0)
        angle = model.open_angle if cfg.open_angle_rad is None else cfg.open_angle_rad
        grasp0 = model.grasp_pose(handle)
        flip = Rotation.from_euler("z", math.pi)
        grasps = [grasp0, Pose.of(grasp0.position, (grasp0.rotation * flip).as_quat())]
        candidates = []
        rejected: dict[str, int] = {}
        for k, grasp in enumerate(grasps):
            keys = self._key_configs(world, q0, grasp, handle, model, angle, rng)
            if isinstance(keys, str):
                rejected[keys] = rejected.get(keys, 0) + 1
                continue
            candidates.append((float(np.linalg.norm(q0 - keys["open"])), k, grasp, keys))
        if not candidates:
            raise NoPlanError("no_feasible_grasp", f"no grasp of the handle has reachable, collision-free key poses ({rejected})", {"rejected": rejected})
        candidates.sort(key=lambda c: c[0])
        failures: dict[str, int] = {}
        messages: dict[str, str] = {}
        for rank, (cost, k, grasp, keys) in enumerate(candidates):
            try:
                builder = self._build(world, q0, start, grasp, keys, handle, model, angle, rng)
            except NoPlanError as exc:
                failures[exc.reason] = failures.get(exc.reason, 0) + 1
                messages.setdefault(exc.reason, str(exc))
                continue
            stats = {
                "collision_checks": world.n_checks,
                "grasp_candidates": len(candidates),
                "grasp_rank": rank,
                "rejected": rejected,
                "failed_candidates": failures,
            }
            info = {"grasp": "flipped" if k else "nominal", "cost_rad": round(cost, 4), "open_angle_rad": round(angle, 4)}
            return Plan(self.task_id, q0, start, tuple(builder.waypoints), time.perf_counter() - t0, info, stats)
        reason = max(failures, key=failures.get)
        raise NoPlanError(
            "no_motion_plan" if reason == "rrt_failed" else reason,
            f"no grasp of the handle has a collision-free plan; {messages[reason]}",
            {"failed_candidates": failures, "messages": messages},
        )

    def _plan_to(self, obs: Observation, goal: Pose) -> Plan:
        """A collision-free joint-space motion (bidirectional RRT) to the grip-site pose ``goal``."""
        from patchdata.tasks.door_opening import planner_handle_model

        t0 = time.perf_counter()
        cfg = self.config
        if "handle/door" not in obs.objects:
            raise NoPlanError("not_perceived", f"perception reports no handle/door, only {sorted(obs.objects)}")
        world = WorldModel(door_scene(obs.objects["handle/door"], planner_handle_model()))
        rng = np.random.default_rng(self.seed)
        q0 = np.asarray(obs.joint_pos, dtype=float)
        start = world.grip_pose(q0)
        free = lambda q: not world.in_collision(q)  # noqa: E731
        q_goal = solve_ik(world, goal, q0, rng, cfg.ik, q_ref=q0, valid=free)
        if q_goal is None:
            raise NoPlanError("goal_unreachable", "no collision-free configuration reaches the goal pose")
        path = birrt(q0, q_goal, world.in_collision, world.limits, cfg.rrt, rng)
        if path is None:
            raise NoPlanError("no_motion_plan", "no collision-free path to the goal pose")
        b = PlanBuilder(start)
        for p in path_waypoints(world, path, cfg.waypoint_spacing_m, cfg.waypoint_rotation_rad):
            b.add("approach", p.q, p.pose, 1.0 if obs.gripper_width < 0.03 else -1.0, step_m=cfg.fast_step_m)
        return Plan(self.task_id, q0, start, tuple(b.waypoints), time.perf_counter() - t0, {"goal": goal.as_dict()}, {"collision_checks": world.n_checks})

    # -- helpers -------------------------------------------------------------------------
    def _door_at(self, world: WorldModel, handle: Pose, model, angle: float) -> None:
        world.set_object_pose("door", model.opened(handle, handle, angle))

    def _pregrasp(self, grasp: Pose) -> Pose:
        back = grasp.rotation.apply([0.0, 0.0, -self.config.pregrasp_m])
        return Pose.of(grasp.position + back, grasp.quat)

    def _key_configs(self, world, q0, grasp, handle, model, angle, rng) -> dict | str:
        cfg = self.config
        free = lambda q: not world.in_collision(q)  # noqa: E731
        self._door_at(world, handle, model, 0.0)
        world.fingers = 0.04
        q_pre = solve_ik(world, self._pregrasp(grasp), q0, rng, cfg.ik, q_ref=q0, valid=free)
        if q_pre is None:
            return "pregrasp_unreachable"
        q_grasp = solve_ik(world, grasp, q_pre, rng, cfg.ik, q_ref=q0, valid=free)
        if q_grasp is None:
            return "grasp_unreachable"
        self._door_at(world, handle, model, angle)
        world.fingers = model.bar_half_size[2] + 0.0005
        world.set_part_enabled("door", "bar", False)
        q_open = solve_ik(world, model.opened(grasp, handle, angle), q_grasp, rng, cfg.ik, q_ref=q0, valid=free)
        world.set_part_enabled("door", "bar", True)
        self._door_at(world, handle, model, 0.0)
        world.fingers = 0.04
        if q_open is None:
            return "open_unreachable"
        return {"pregrasp": q_pre, "grasp": q_grasp, "open": q_open}

    def _build(self, world, q0, start, grasp, keys, handle, model, angle, rng) -> PlanBuilder:
        cfg = self.config
        b = PlanBuilder(start)
        self._door_at(world, handle, model, 0.0)
        world.fingers = 0.04
        path = birrt(q0, keys["pregrasp"], world.in_collision, world.limits, cfg.rrt, rng)
        if path is None:
            raise NoPlanError("rrt_failed", "no collision-free path to the pre-grasp pose")
        for p in path_waypoints(world, path, cfg.waypoint_spacing_m, cfg.waypoint_rotation_rad):
            b.add("approach", p.q, p.pose, -1.0, step_m=cfg.fast_step_m)
        line = cartesian_line(world, keys["pregrasp"], self._pregrasp(grasp), grasp, cfg.line_step_m, rng, q_ref=q0, name="reach")
        for p in line:
            b.add("reach", p.q, p.pose, -1.0, step_m=cfg.slow_step_m)
        q_prev = line[-1].q
        world.fingers = model.bar_half_size[2] + 0.0005
        b.add("grasp", q_prev, grasp, 1.0, step_m=cfg.slow_step_m)
        # Once grasped, the bar moves with the hand: the turn is checked for the arm and hand
        # against the panel, the neck and the table, not for the fingers against the bar.
        world.set_part_enabled("door", "bar", False)
        end = model.opened(grasp, handle, angle)
        radius = float(np.linalg.norm(np.cross(grasp.position - model.hinge(handle)[0], model.hinge(handle)[1])))
        n = max(1, int(math.ceil(radius * angle / cfg.turn_step_m)))
        near = IKConfig(restarts=2, restart_noise_rad=0.05)
        for i in range(1, n + 1):
            pose = screw_interpolate(grasp, end, i / n)
            q = solve_ik(world, pose, q_prev, rng, near, q_ref=q0)
            if q is None:
                raise NoPlanError("ik_failed", f"turn: no inverse kinematics solution at {i}/{n} of the opening")
            if np.max(np.abs(q - q_prev)) > 0.35:
                raise NoPlanError("ik_discontinuous", "turn: the arm would jump between waypoints")
            sub = interpolate(q_prev, q, cfg.resolution_rad)
            for j, qs in enumerate(sub[1:], start=1):
                self._door_at(world, handle, model, angle * (i - 1 + j / (len(sub) - 1)) / n)
                if world.in_collision(qs):
                    raise NoPlanError("line_blocked", f"turn: the arm collides with the door or table at {i}/{n} of the opening")
            b.add("turn", q, pose, 1.0, step_m=cfg.slow_step_m)
            q_prev = q
        world.set_part_enabled("door", "bar", True)
        world.fingers = 0.04
        b.add("release", q_prev, end, -1.0, step_m=cfg.slow_step_m)
        # Back off along the approach axis; where the arm cannot (the open door can take the
        # hand to the edge of its workspace), half as far, or straight up; else stay.
        backs = [end.rotation.apply([0.0, 0.0, -cfg.retreat_m]), end.rotation.apply([0.0, 0.0, -cfg.retreat_m / 2]), np.array([0.0, 0.0, cfg.retreat_m])]
        for offset in backs:
            try:
                line = cartesian_line(world, q_prev, end, Pose.of(end.position + offset, end.quat), cfg.line_step_m, rng, q_ref=q0, name="retreat")
            except NoPlanError:
                continue
            for p in line:
                b.add("retreat", p.q, p.pose, -1.0, step_m=cfg.fast_step_m)
            break
        return b
