"""The model-based planner for ``shape-insertion`` (paper section IV-B).

From the perceived poses of the piece, its goal slot and the obstacle (nothing else), it
builds the approximate scene -- table, board (a base plate and a top layer with the goal slot
cut out, placed from the perceived slot), the piece (resting on the board at its perceived
x, y and yaw) and the obstacle (its known box at the perceived pose, padded by 2 mm, and a
halo grown by 1 cm horizontally and 4 mm vertically, twice its perception error, that the
free motions keep out of) -- and plans:

1. ``approach``  -- bidirectional RRT from the start configuration to above the knob,
2. ``descend``   -- straight down onto the knob,
3. ``grasp``     -- close the gripper (the model attaches the piece to the hand),
4. ``lift``      -- straight up to the carry height (with an obstacle: 1 cm above its halo),
5. ``transport`` -- bidirectional RRT to above the perceived slot, piece in hand,
6. ``insert``    -- a straight top-down descent into the perceived slot, in 5 mm steps near
   the board, down to where the piece would rest on the slot floor,
7. ``press``     -- command ``press_m`` below that: the model predicts contact there and
   expects the hand to stop where the piece meets the floor,
8. ``release`` and ``retreat`` -- open the gripper and move straight up.

Planning to another goal (Algorithm 2: "replan to a sample of the skill's initiation set"):
``plan(obs, goal=pose)`` plans to a grip-site pose with the piece in hand instead of the
slot -- the same approach, grasp and lift, then ``transport`` to above the goal and
``place``, a straight descent to it; the plan ends there (the skill takes over). The goal's
position is kept; its yaw is replaced by the grasp's aligned hand yaw nearest to it (the
piece's symmetry makes a sampled yaw ambiguous, and the skill starts with the piece aligned
with the slot, as every demonstration does). When the hand already holds the piece (a
recovery after an unexpected transition mid-plan) the plan starts with ``escape``, a straight
lift out of contact to the carry height, then transports and places.

Grasps: the knob is a cylinder, so grasps are the hand yaws around it (``grasp_yaws`` of them
over a full turn); at the slot the hand turns so that the piece matches the slot up to the
piece's symmetry. Among the grasps whose plan is collision-free the one that minimises
|q_0 - q_{n+1}| is chosen, q_{n+1} being the configuration with the piece seated: candidates
are ranked by that cost from inverse kinematics of their key poses, then planned in order.
With an obstacle, grasps whose open hand at the knob comes within the obstacle's halo rank
after the others (the descent passes there with the fingers 8 cm apart, and the box's error
is 5 mm); planning to a goal, so do grasps whose hand would come within the halo once the
skill has seated the piece in the perceived slot (the skill finishes there, and nothing else
checks that pose; the piece's symmetry may turn the goal's yaw for it).

Usage::

    from patchdata.planning.shape_insertion_planner import InsertionPlanner
    obs = task.reset(trial=3, seed=0)
    plan = InsertionPlanner().plan(obs)          # raises NoPlanError when none exists
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from patchdata.geometry import Pose, yaw_quat
from patchdata.planning.ik import IKConfig, solve_ik
from patchdata.planning.plan import NoPlanError, Plan, PlanBuilder
from patchdata.planning.rrt import RRTConfig, birrt
from patchdata.planning.segments import PathPoint, cartesian_line, path_waypoints
from patchdata.planning.world_model import ObjectModel, Scene, Shape, WorldModel, compose
from patchdata.tasks import board
from patchdata.tasks.base import Observation, TABLE_HALF_SIZE, TABLE_TOP_Z, down_quat, grip_yaw
from patchdata.config import DictConfig

SYMMETRY = {"rectangle": math.pi, "square": math.pi / 2, "circle": 0.0}
"""Rotation that maps each piece onto itself (0 for the disc: any rotation)."""


@dataclass(frozen=True)
class InsertionPlannerConfig(DictConfig):
    """Settings of the shape-insertion planner."""

    rrt: RRTConfig = field(default_factory=RRTConfig)
    ik: IKConfig = field(default_factory=IKConfig)
    grasp_yaws: int = 24
    """Hand yaws sampled around the knob, evenly over a full turn (15 degrees apart: next to
    the obstacle the open fingers must lie within about 20 degrees of its face)."""
    grasp_depth_m: float = 0.010
    """Grip site this far below the top of the knob: the fingertips stay 6 mm above the piece,
    three standard deviations of the perceived height."""
    pregrasp_height_m: float = 0.06
    lift_height_m: float = 0.04
    """Height of the piece's bottom above the board at the end of the lift and at the start of
    the descent; with an obstacle, at least ``carry_over_obstacle_m`` above its padding."""
    carry_over_obstacle_m: float = 0.01
    line_step_m: float = 0.02
    fine_zone_m: float = 0.01
    """Above the board surface by less than this, the descent goes in ``insert_step_m`` steps."""
    insert_step_m: float = 0.005
    press_m: float = 0.01
    release_lift_m: float = 0.004
    """The gripper opens this far above the seated pose, clear of a floor a little higher
    than modelled."""
    retreat_m: float = 0.06
    waypoint_spacing_m: float = 0.03
    waypoint_rotation_rad: float = 0.25
    obstacle_clearance_m: float = 0.01
    """Horizontal padding of the perceived obstacle in the free motions (approach and
    transport): twice its 5 mm per-axis perception error."""
    obstacle_clearance_z_m: float = 0.004
    """Vertical padding of the perceived obstacle in the free motions: twice its 2 mm height error."""
    obstacle_near_clearance_m: float = 0.002
    """Padding of the obstacle in the vertical motions at the piece and at the slot, whose
    place the task fixes (the obstacle may stand a few millimetres from both)."""
    fast_step_m: float = 0.015
    slow_step_m: float = 0.005
    """Largest translation per control step in free space and near the board."""


def board_frame_from_slot(slot: Pose, shape: str) -> Pose:
    """The board frame implied by the perceived slot pose (slot centre on the board surface)."""
    yaw = slot.yaw
    cx, cy = board.cell_center(shape)
    rot = Pose.of([0.0, 0.0, 0.0], yaw_quat(yaw)).rotation
    origin = slot.position - rot.apply([cx, cy, board.BOARD_HEIGHT])
    return Pose.of(origin, yaw_quat(yaw))


def board_shapes(board_pose: Pose, shape: str) -> list[Shape]:
    """The board as boxes: a base plate and a top layer with the goal slot cut out."""
    slot = board.SLOTS[shape]
    cx, cy = board.cell_center(shape)
    hx, hy = slot.half_x, slot.half_y  # the disc slot is modelled by its bounding square
    bx, by = board.BOARD_HALF_X, board.BOARD_HALF_Y
    hb = board.BASE_THICKNESS / 2
    zt = board.BASE_THICKNESS + board.SLOT_DEPTH / 2
    hd = board.SLOT_DEPTH / 2
    local = [
        ("base", (bx, by, hb), (0.0, 0.0, hb)),
        ("top_left", (bx, (cy - hy + by) / 2, hd), (0.0, (-by + cy - hy) / 2, zt)),
        ("top_right", (bx, (by - cy - hy) / 2, hd), (0.0, (by + cy + hy) / 2, zt)),
        ("top_front", ((cx - hx + bx) / 2, hy, hd), ((-bx + cx - hx) / 2, cy, zt)),
        ("top_back", ((bx - cx - hx) / 2, hy, hd), ((bx + cx + hx) / 2, cy, zt)),
    ]
    out = []
    for name, half, pos in local:
        if min(half) <= 0:
            continue
        out.append(Shape.box(f"board_{name}", half, compose(board_pose, Pose.of(pos))))
    return out


def piece_parts(shape: str) -> tuple[Shape, ...]:
    """The piece in its own frame (origin at the bottom-face centre): body and knob."""
    spec = board.PIECES[shape]
    ht = board.PIECE_THICKNESS / 2
    if spec.kind == "disc":
        body = Shape.cylinder("body", spec.radius, ht, Pose.of([0, 0, ht]))
    else:
        body = Shape.box("body", (spec.half_x, spec.half_y, ht), Pose.of([0, 0, ht]))
    knob = Shape.cylinder("knob", board.KNOB_RADIUS, board.KNOB_HEIGHT / 2, Pose.of([0, 0, board.PIECE_THICKNESS + board.KNOB_HEIGHT / 2]))
    return (body, knob)


def insertion_scene(
    objects: dict[str, Pose],
    shape: str,
    obstacle_clearance_m: float = 0.01,
    obstacle_clearance_z_m: float = 0.004,
    obstacle_near_clearance_m: float = 0.002,
    piece_in_hand: bool = False,
) -> tuple[Scene, dict]:
    """The approximate scene from perceived ``objects``; also returns the derived frames.

    The obstacle is a box of the known size at its perceived pose, padded by
    ``obstacle_near_clearance_m``, plus a larger ``obstacle_halo`` (grown by the horizontal
    and vertical clearances) that the planner switches on for the free motions.
    """
    for key in (f"piece/{shape}", f"slot/{shape}"):
        if key not in objects:
            raise NoPlanError("not_perceived", f"perception reports no {key}")
    slot = objects[f"slot/{shape}"]
    board_pose = board_frame_from_slot(slot, shape)
    surface_z = board_pose.position[2] + board.BOARD_HEIGHT
    piece_seen = objects[f"piece/{shape}"]
    # The piece rests flat on the board: perceived x, y and yaw, height from the board model;
    # a piece in the hand is where perception sees it.
    piece_z = piece_seen.pos[2] if piece_in_hand else surface_z
    piece = Pose.of([piece_seen.pos[0], piece_seen.pos[1], piece_z], yaw_quat(piece_seen.yaw))
    static = [Shape.box("table", TABLE_HALF_SIZE, Pose.of([0.0, 0.0, TABLE_TOP_Z - TABLE_HALF_SIZE[2]]))]
    static += board_shapes(board_pose, shape)
    if "obstacle/box" in objects:
        ob = objects["obstacle/box"]
        sx, sy, sz = (v / 2 for v in board.OBSTACLE_SIZE)
        pose = Pose.of(ob.position, yaw_quat(ob.yaw))
        static.append(Shape.box("obstacle", (sx, sy, sz), pose, clearance=obstacle_near_clearance_m))
        halo = (sx + obstacle_clearance_m, sy + obstacle_clearance_m, sz + obstacle_clearance_z_m)
        static.append(Shape.box("obstacle_halo", halo, pose))
    scene = Scene(static=tuple(static), objects=(ObjectModel("piece", piece, piece_parts(shape)),))
    frames = {"board": board_pose, "slot": Pose.of(slot.position, yaw_quat(slot.yaw)), "piece": piece, "surface_z": surface_z}
    if "obstacle/box" in objects:
        frames["obstacle_top_z"] = objects["obstacle/box"].position[2] + board.OBSTACLE_SIZE[2] / 2 + obstacle_clearance_z_m
    return scene, frames


@dataclass(frozen=True)
class GraspCandidate:
    """One grasp (hand yaw around the knob) and its key configurations."""

    grasp_yaw: float
    place_yaw: float
    relative_yaw: float
    poses: dict
    qs: dict
    cost: float
    finish_clash: int = 0
    """Planning to a goal beside an obstacle, how near the hand comes to it once the skill has
    seated the piece in the perceived slot at this grasp: 0 clear of the obstacle's halo, 1
    inside the halo, 2 inside its 2 mm padding (:meth:`InsertionPlanner._finish_clash`)."""
    pick_in_halo: bool = False
    """With an obstacle: the open hand at the grasp comes within the obstacle's halo (the
    perceived box grown by about twice its perception error). The descent to the knob passes
    the same place, so an open finger can touch the real box; such grasps rank last."""
    quarter_turns: int = 0
    """Symmetry turns of the goal's yaw away from the sampled one (:meth:`InsertionPlanner._candidates`)."""


FINISH_STREAM = 7
"""Random stream of the finish check's inverse kinematics (:meth:`InsertionPlanner._finish_clash`)."""


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


class InsertionPlanner:
    """Plans shape insertion on the approximate model built from perceived poses."""

    task_id = "shape-insertion"

    def __init__(self, config: InsertionPlannerConfig | None = None, seed: int = 0) -> None:
        self.config = config or InsertionPlannerConfig()
        self.seed = seed

    # -- public --------------------------------------------------------------------------
    def plan(self, obs: Observation, shape: str | None = None, goal: Pose | None = None) -> Plan:
        """A plan from the observed state to the slot (or to ``goal``), or :class:`NoPlanError`."""
        t0 = time.perf_counter()
        shape = shape or _shape_from(obs)
        cfg = self.config
        rng = np.random.default_rng(self.seed)
        holding = goal is not None and self.holding(obs, shape)
        scene, frames = insertion_scene(
            obs.objects, shape, cfg.obstacle_clearance_m, cfg.obstacle_clearance_z_m, cfg.obstacle_near_clearance_m, piece_in_hand=holding
        )
        world = WorldModel(scene)
        q0 = np.asarray(obs.joint_pos, dtype=float)
        start = world.grip_pose(q0)
        if holding:
            return self._plan_held(world, q0, start, obs, shape, frames, goal, rng, t0)
        if world.in_collision(q0):
            raise NoPlanError("start_in_collision", "the start configuration collides in the model")
        candidates, rejected = self._candidates(world, q0, shape, frames, rng, goal)
        if not candidates:
            raise NoPlanError("no_feasible_grasp", f"no grasp of the {shape} piece has collision-free, reachable key poses", {"rejected": rejected})
        failures: dict[str, int] = {}
        messages: dict[str, str] = {}
        for rank, cand in enumerate(candidates):
            try:
                builder = self._build(world, q0, start, cand, frames, rng, goal is not None)
            except NoPlanError as exc:
                failures[exc.reason] = failures.get(exc.reason, 0) + 1
                messages.setdefault(exc.reason, str(exc))
                world.reset_objects()
                self._halo(world, True)
                continue
            stats = {
                "collision_checks": world.n_checks,
                "grasp_candidates": len(candidates),
                "grasp_rank": rank,
                "rejected": rejected,
                "failed_candidates": failures,
            }
            grasp = {
                "grasp_yaw_rad": round(cand.grasp_yaw, 4),
                "place_yaw_rad": round(cand.place_yaw, 4),
                "relative_yaw_rad": round(cand.relative_yaw, 4),
                "cost_rad": round(cand.cost, 4),
                **({"pick_in_halo": cand.pick_in_halo} if "obstacle_top_z" in frames else {}),
                **({"finish_clash": cand.finish_clash, "quarter_turns": cand.quarter_turns} if goal is not None and "obstacle_top_z" in frames else {}),
                **({"goal": cand.poses["seat"].as_dict()} if goal is not None else {}),
            }
            return Plan(self.task_id, q0, start, tuple(builder.waypoints), time.perf_counter() - t0, grasp, stats)
        reason = max(failures, key=failures.get)
        raise NoPlanError(
            "no_motion_plan" if reason == "rrt_failed" else reason,
            f"none of {len(candidates)} grasps has a collision-free plan; {messages.get(reason, reason)}",
            {"failed_candidates": failures, "rejected": rejected, "messages": messages},
        )

    # -- grasps --------------------------------------------------------------------------
    def _key_poses(self, shape: str, frames: dict, grasp_yaw: float, place_yaw: float) -> dict:
        cfg = self.config
        grip_above_bottom = board.PIECE_THICKNESS + board.KNOB_HEIGHT - cfg.grasp_depth_m
        surface = frames["surface_z"]
        piece, slot = frames["piece"], frames["slot"]
        gq, pq = down_quat(grasp_yaw), down_quat(place_yaw)
        grasp = piece.position + [0.0, 0.0, grip_above_bottom]
        lift = cfg.lift_height_m
        if "obstacle_top_z" in frames:
            lift = max(lift, frames["obstacle_top_z"] + cfg.carry_over_obstacle_m - surface)
        carry = surface + lift + grip_above_bottom
        seat = surface - board.SLOT_DEPTH + grip_above_bottom
        return {
            "pregrasp": Pose.of(grasp + [0, 0, cfg.pregrasp_height_m], gq),
            "grasp": Pose.of(grasp, gq),
            "lift": Pose.of([grasp[0], grasp[1], carry], gq),
            "above": Pose.of([slot.pos[0], slot.pos[1], carry], pq),
            "seat": Pose.of([slot.pos[0], slot.pos[1], seat], pq),
            "press": Pose.of([slot.pos[0], slot.pos[1], seat - cfg.press_m], pq),
        }

    def _candidates(self, world: WorldModel, q0: np.ndarray, shape: str, frames: dict, rng, goal: Pose | None = None) -> tuple[list[GraspCandidate], dict]:
        rejected: dict[str, int] = {}
        out = self._grasps(world, q0, shape, frames, rng, goal, 0, rejected)
        beside_obstacle = goal is not None and "obstacle_top_z" in frames
        if beside_obstacle and out and all(c.finish_clash for c in out) and 0.0 < SYMMETRY[shape] < math.pi:
            # every grasp's fingers would close towards the obstacle once seated: the piece's
            # symmetry allows the quarter turn, which closes them across it (its own stream)
            for turns in (1, -1):  # a half turn apart: the same finger axis, other wrist angles
                turned = self._grasps(world, q0, shape, frames, np.random.default_rng([self.seed, FINISH_STREAM, turns + 1]), goal, turns, {})
                out += [c for c in turned if c.finish_clash < min(o.finish_clash for o in out)]
        out.sort(key=lambda c: (c.pick_in_halo, c.finish_clash, c.quarter_turns != 0, c.cost))
        return out, rejected

    def _grasps(
        self, world: WorldModel, q0: np.ndarray, shape: str, frames: dict, rng, goal: Pose | None, quarter_turns: int, rejected: dict[str, int]
    ) -> list[GraspCandidate]:
        """The reachable grasp candidates (:meth:`_candidates`); ``quarter_turns`` turns a goal's
        yaw by that many of the piece's symmetry angles away from the sampled one."""
        cfg = self.config
        piece_yaw = frames["piece"].yaw
        slot_yaw = frames["slot"].yaw
        sym = SYMMETRY[shape]
        check_finish = goal is not None and "obstacle_top_z" in frames
        out: list[GraspCandidate] = []
        for k in range(cfg.grasp_yaws):
            rel = -math.pi + 2 * math.pi * k / cfg.grasp_yaws
            grasp_yaw = _wrap(piece_yaw + rel)
            if sym > 0:
                turn = slot_yaw - piece_yaw
                turn = turn - sym * round(turn / sym)
            else:
                turn = 0.0
            place_yaw = grasp_yaw + turn
            poses = self._key_poses(shape, frames, grasp_yaw, place_yaw)
            if goal is not None:
                seated = poses["seat"].position
                poses = self._goal_poses(poses, goal, shape, quarter_turns)
                place_yaw = grip_yaw_of(poses["seat"])
            qs, why = self._key_configs(world, q0, poses, frames, rng)
            if qs is None:
                world.reset_objects()
                rejected[why] = rejected.get(why, 0) + 1
                continue
            cost = float(np.linalg.norm(q0 - qs["seat"]))
            clash = self._finish_clash(world, Pose.of(seated, poses["seat"].quat), qs["seat"], q0) if check_finish else 0
            world.reset_objects()
            pick_in_halo = self._in_halo(world, qs["grasp"])
            out.append(GraspCandidate(grasp_yaw, place_yaw, rel, poses, qs, cost, clash, pick_in_halo, quarter_turns))
        return out

    def _finish_clash(self, world: WorldModel, finish: Pose, q_goal: np.ndarray, q0: np.ndarray) -> int:
        """How near the hand, piece in hand and seated in the perceived slot at ``finish``, comes
        to the obstacle (:attr:`GraspCandidate.finish_clash`; 2 where no inverse kinematics
        reaches it): the skill ends there, and no plan checks it. A 4 cm box beside the slot can
        touch a finger's outside when the fingers close towards it. Its own random stream, so
        that the other candidates' plans do not change."""
        near = IKConfig(restarts=2, restart_noise_rad=0.05)
        q = solve_ik(world, finish, q_goal, np.random.default_rng([self.seed, FINISH_STREAM]), near, q_ref=q0)
        if q is None:
            return 2
        self._halo(world, False)
        near_clash = world.in_collision(q)
        self._halo(world, True)
        return 2 if near_clash else int(world.in_collision(q))

    def _in_halo(self, world: WorldModel, q: np.ndarray) -> bool:
        """Whether the hand at ``q`` (nothing held: its fingers open) is inside the obstacle's
        halo (False without an obstacle)."""
        if not world.has_static("obstacle_halo"):
            return False
        self._halo(world, True)
        return bool(world.in_collision(q))

    FREE_MOTION_POSES = ("pregrasp", "lift", "above")
    """Key poses that start or end a free (RRT) motion: checked with the obstacle's halo."""

    def _halo(self, world: WorldModel, on: bool) -> None:
        """Switch the obstacle's free-motion padding on or off."""
        if world.has_static("obstacle_halo"):
            world.set_static_enabled("obstacle_halo", on)

    def _key_configs(self, world: WorldModel, q0: np.ndarray, poses: dict, frames: dict, rng) -> tuple[dict | None, str]:
        # The first key pose gets the full restarts; the others follow it (a collision there
        # is usually the hand's own, which other arm postures do not cure).
        chained = replace(self.config.ik, restarts=min(2, self.config.ik.restarts))
        free = lambda q: not world.in_collision(q)  # noqa: E731
        qs = {}
        seed = q0
        for name in ("pregrasp", "grasp", "lift", "above", "seat"):
            if name == "lift":
                world.attach("piece", poses["grasp"], fingers=board.KNOB_RADIUS + 0.0005)
            self._halo(world, name in self.FREE_MOTION_POSES)
            ik = self.config.ik if name == "pregrasp" else chained
            q = solve_ik(world, poses[name], seed, rng, ik, q_ref=q0, valid=free)
            if q is None:
                self._halo(world, True)
                return None, f"{name}_unreachable"
            qs[name] = seed = q
        self._halo(world, True)
        return qs, ""

    # -- the plan ------------------------------------------------------------------------
    def _build(self, world: WorldModel, q0: np.ndarray, start: Pose, cand: GraspCandidate, frames: dict, rng, to_goal: bool = False) -> PlanBuilder:
        cfg = self.config
        poses, qs = cand.poses, cand.qs
        fast, slow = cfg.fast_step_m, cfg.slow_step_m
        b = PlanBuilder(start)
        world.reset_objects()
        self._halo(world, True)
        path = birrt(q0, qs["pregrasp"], world.in_collision, world.limits, cfg.rrt, rng)
        if path is None:
            raise NoPlanError("rrt_failed", "no collision-free path to the pre-grasp pose")
        for p in path_waypoints(world, path, cfg.waypoint_spacing_m, cfg.waypoint_rotation_rad):
            b.add("approach", p.q, p.pose, -1.0, step_m=fast)
        self._halo(world, False)
        line = cartesian_line(world, qs["pregrasp"], poses["pregrasp"], poses["grasp"], cfg.line_step_m, rng, q_ref=q0, name="descend")
        for p in line:
            b.add("descend", p.q, p.pose, -1.0, step_m=slow)
        q_grasp = line[-1].q
        world.attach("piece", poses["grasp"], fingers=board.KNOB_RADIUS + 0.0005)
        b.add("grasp", q_grasp, poses["grasp"], 1.0, step_m=slow)
        line = cartesian_line(world, q_grasp, poses["grasp"], poses["lift"], cfg.line_step_m, rng, q_ref=q0, name="lift")
        for p in line:
            b.add("lift", p.q, p.pose, 1.0, step_m=slow)
        q_lift = line[-1].q
        self._halo(world, True)
        path = birrt(q_lift, qs["above"], world.in_collision, world.limits, cfg.rrt, rng)
        if path is None:
            raise NoPlanError("rrt_failed", "no collision-free path from the lift to above the slot")
        for p in path_waypoints(world, path, cfg.waypoint_spacing_m, cfg.waypoint_rotation_rad):
            b.add("transport", p.q, p.pose, 1.0, step_m=fast)
        self._halo(world, False)
        if to_goal:
            for p in cartesian_line(world, path[-1], poses["above"], poses["seat"], cfg.line_step_m, rng, q_ref=q0, name="place"):
                b.add("place", p.q, p.pose, 1.0, step_m=slow)
            self._halo(world, True)
            return b
        for p in self._descent(world, path[-1], poses["above"], poses["seat"], frames, q0, rng):
            b.add("insert", p.q, p.pose, 1.0, step_m=slow)
        near = IKConfig(restarts=2, restart_noise_rad=0.05)
        q_last = b.waypoints[-1].q
        q_seat = solve_ik(world, poses["seat"], q_last, rng, near, q_ref=q0)
        q_press = solve_ik(world, poses["press"], q_last, rng, near, q_ref=q0)
        if q_seat is None or q_press is None:
            raise NoPlanError("ik_failed", "no inverse kinematics solution for the seated or press pose")
        if world.in_collision(q_seat):
            raise NoPlanError("line_blocked", "the seated pose collides in the model")
        contact = world.penetrates(q_press)
        b.add("press", q_seat, poses["press"], 1.0, expected=poses["seat"], contact=contact, step_m=slow, q_target=q_press)
        release = Pose.of(poses["seat"].position + [0, 0, cfg.release_lift_m], poses["seat"].quat)
        q_release = solve_ik(world, release, q_seat, rng, near, q_ref=q0)
        if q_release is None:
            raise NoPlanError("ik_failed", "no inverse kinematics solution for the release pose")
        world.detach(q_release)
        b.add("release", q_release, release, -1.0, step_m=slow)
        up = Pose.of(release.position + [0, 0, cfg.retreat_m], release.quat)
        for p in cartesian_line(world, q_release, release, up, cfg.line_step_m, rng, q_ref=q0, name="retreat"):
            b.add("retreat", p.q, p.pose, -1.0, step_m=fast)
        self._halo(world, True)
        return b

    # -- planning to a goal ----------------------------------------------------------------
    def holding(self, obs: Observation, shape: str) -> bool:
        """Whether the observation shows the piece held in the closed gripper."""
        piece = obs.objects.get(f"piece/{shape}")
        if piece is None or obs.gripper_width > 2 * board.KNOB_RADIUS + 0.008:
            return False
        grip_above_bottom = board.PIECE_THICKNESS + board.KNOB_HEIGHT - self.config.grasp_depth_m
        below = np.asarray(obs.eef_pos) - np.array([0.0, 0.0, grip_above_bottom])
        return bool(np.linalg.norm(piece.position - below) < 0.02)

    def _goal_poses(self, poses: dict, goal: Pose, shape: str, quarter_turns: int = 0) -> dict:
        """The key poses with ``above`` and ``seat`` moved to the goal (module docstring), the
        goal's yaw turned by ``quarter_turns`` symmetry angles."""
        cfg = self.config
        place = grip_yaw_of(poses["seat"])
        sym = SYMMETRY[shape]
        wanted = grip_yaw_of(goal)
        yaw = place + sym * (round((wanted - place) / sym) + quarter_turns) if sym > 0 else place
        quat = down_quat(yaw)
        carry = max(poses["above"].pos[2], goal.pos[2] + cfg.pregrasp_height_m / 2)
        out = dict(poses)
        out["above"] = Pose.of([goal.pos[0], goal.pos[1], carry], quat)
        out["seat"] = Pose.of(goal.position, quat)
        out.pop("press", None)
        return out

    def _plan_held(self, world: WorldModel, q0: np.ndarray, start: Pose, obs: Observation, shape: str, frames: dict, goal: Pose, rng, t0: float) -> Plan:
        """From the piece in hand: escape straight up, transport to above the goal, place."""
        cfg = self.config
        world.attach("piece", start, fingers=board.KNOB_RADIUS + 0.0005)
        piece_yaw = frames["piece"].yaw
        held_rel = piece_yaw - grip_yaw_of(start)
        slot_yaw = frames["slot"].yaw
        sym = SYMMETRY[shape]
        place = slot_yaw - held_rel
        wanted = grip_yaw_of(goal)
        yaw = place + sym * round((wanted - place) / sym) if sym > 0 else grip_yaw_of(start)
        quat = down_quat(yaw)
        grip_above_bottom = board.PIECE_THICKNESS + board.KNOB_HEIGHT - cfg.grasp_depth_m
        lift = cfg.lift_height_m
        if "obstacle_top_z" in frames:
            lift = max(lift, frames["obstacle_top_z"] + cfg.carry_over_obstacle_m - frames["surface_z"])
        carry = max(frames["surface_z"] + lift + grip_above_bottom, start.pos[2])
        up = Pose.of([start.pos[0], start.pos[1], carry], start.quat)
        above = Pose.of([goal.pos[0], goal.pos[1], max(carry, goal.pos[2] + cfg.pregrasp_height_m / 2)], quat)
        target = Pose.of(goal.position, quat)
        b = PlanBuilder(start)
        self._halo(world, False)
        # out of contact: the piece may touch the board where the model has it penetrate
        line = cartesian_line(world, q0, start, up, cfg.line_step_m, rng, q_ref=q0, in_collision=lambda q: False, name="escape")
        for p in line:
            b.add("escape", p.q, p.pose, 1.0, step_m=cfg.slow_step_m)
        q_up = line[-1].q
        near = IKConfig(restarts=3, restart_noise_rad=0.1)
        self._halo(world, True)
        q_above = solve_ik(world, above, q_up, rng, self.config.ik, q_ref=q0, valid=lambda q: not world.in_collision(q))
        if q_above is None:
            raise NoPlanError("goal_unreachable", "no collision-free configuration above the goal")
        path = birrt(q_up, q_above, world.in_collision, world.limits, cfg.rrt, rng)
        if path is None:
            raise NoPlanError("no_motion_plan", "no collision-free path from the lift to above the goal")
        for p in path_waypoints(world, path, cfg.waypoint_spacing_m, cfg.waypoint_rotation_rad):
            b.add("transport", p.q, p.pose, 1.0, step_m=cfg.fast_step_m)
        self._halo(world, False)
        for p in cartesian_line(world, path[-1], above, target, cfg.line_step_m, rng, ik=near, q_ref=q0, name="place"):
            b.add("place", p.q, p.pose, 1.0, step_m=cfg.slow_step_m)
        self._halo(world, True)
        grasp = {"held": True, "place_yaw_rad": round(yaw, 4), "goal": target.as_dict()}
        return Plan(self.task_id, q0, start, tuple(b.waypoints), time.perf_counter() - t0, grasp, {"collision_checks": world.n_checks})

    def _descent(self, world: WorldModel, q_above: np.ndarray, above: Pose, seat: Pose, frames: dict, q0: np.ndarray, rng) -> list[PathPoint]:
        """Top-down into the slot: coarse steps to the fine zone, then ``insert_step_m`` steps.

        The descent ends one fine step above the seated pose; the press waypoint covers the
        rest, so that no waypoint without predicted contact ends exactly on the slot floor.
        """
        cfg = self.config
        grip_above_bottom = board.PIECE_THICKNESS + board.KNOB_HEIGHT - cfg.grasp_depth_m
        fine_top = Pose.of([seat.pos[0], seat.pos[1], frames["surface_z"] + cfg.fine_zone_m + grip_above_bottom], seat.quat)
        last = Pose.of(seat.position + [0.0, 0.0, cfg.insert_step_m], seat.quat)
        pts = cartesian_line(world, q_above, above, fine_top, cfg.line_step_m, rng, q_ref=q0, name="insert")
        pts += cartesian_line(world, pts[-1].q, fine_top, last, cfg.insert_step_m, rng, q_ref=q0, name="insert")
        return pts


def grip_yaw_of(pose: Pose) -> float:
    """The yaw of a downward grip-site pose."""
    return grip_yaw(np.array(pose.quat))


def _shape_from(obs: Observation) -> str:
    shapes = [key.split("/", 1)[1] for key in obs.objects if key.startswith("slot/")]
    if len(shapes) != 1:
        raise NoPlanError("not_perceived", f"expected one perceived goal slot, got {sorted(obs.objects)}")
    return shapes[0]
