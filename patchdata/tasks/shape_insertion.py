"""The ``shape-insertion`` task: a Franka Panda inserts knob-puzzle pieces into a board.

Physics (DESIGN section 3): a 4 x 2 knob-puzzle board at a fixed place on the table, three
free pieces (rectangle, circle, square) with a cylindrical knob to grasp, slots 2 mm wider
than their pieces on each side. A trial is (shape, start cell): 21 trials. With
``obstacle=True`` a 7 x 8 x 4 cm box stands across the straight path from start to goal.

Per trial only the goal slot is open; the two other task slots hold flush plugs (the rest of
the puzzle, seated), so a piece can start on any of the 7 other cells and rest flat.

Usage::

    from patchdata.tasks import make
    task = make("shape-insertion")
    obs = task.reset(trial=0, seed=0)
    task.outcome()          # Outcome(outcome='failure', reason='not_in_slot', ...)
"""

from __future__ import annotations

import functools
import math

import numpy as np

from patchdata._runtime import import_robosuite
from patchdata.geometry import Pose, yaw_quat
from patchdata.tasks import board
from patchdata.tasks.base import TABLE_TOP_Z, Task, TaskConfig, table_arena
from patchdata.tasks.outcome import Outcome, classify_insertion

BOARD_ORIGIN = np.array([0.0, 0.0, TABLE_TOP_Z])
"""Board frame origin in the world: on the table surface under the board centre."""
PARK_POSITIONS = {"rectangle": (0.33, -0.3), "circle": (0.33, 0.3), "square": (0.2, 0.4)}
"""Where pieces not used in a trial wait, on the table beyond the board."""
START_JITTER_M = 0.004
START_YAW_JITTER_DEG = 8.0

WOOD = (0.78, 0.62, 0.42, 1.0)
PIECE_RGBA = {"rectangle": (0.85, 0.15, 0.15, 1.0), "circle": (0.15, 0.35, 0.85, 1.0), "square": (0.2, 0.7, 0.25, 1.0)}
PLUG_RGBA = (0.6, 0.45, 0.3, 1.0)
SLOT_FLOOR = (0.35, 0.25, 0.17, 1.0)
KNOB_FRICTION = (1.2, 0.004, 0.0001)
"""Finger pads on the knob: rubber-like sliding friction and, with condim 4, torsional
friction for the pads' contact patch (4 mm), which resists the piece pivoting about the
axis through both pads."""
BOARD_FRICTION = (0.5, 0.005, 0.0001)
"""Sliding, torsional, rolling friction of the board (MuJoCo uses the larger of two
geoms' coefficients: wood on wood, 0.5)."""


def _geom_box(loc, half, name, rgba=WOOD, kind="all", quat=None):
    return {"type": "box", "size": list(half), "loc": list(loc), "name": name, "rgba": rgba, "kind": kind, "quat": quat}


def board_geoms() -> list[dict]:
    """Collision and visual geoms of the board, in the board frame (z up from the table)."""
    geoms: list[dict] = []
    hb = board.BASE_THICKNESS / 2
    geoms.append(_geom_box((0, 0, hb), (board.BOARD_HALF_X, board.BOARD_HALF_Y, hb), "base", rgba=SLOT_FLOOR))
    top_z = board.BASE_THICKNESS + board.SLOT_DEPTH / 2
    hd = board.SLOT_DEPTH / 2
    inner_x = board.GRID_ROWS * board.CELL_PITCH / 2
    inner_y = board.GRID_COLS * board.CELL_PITCH / 2
    m = board.BOARD_MARGIN / 2
    for sign in (-1, 1):
        geoms.append(_geom_box((sign * (inner_x + m), 0, top_z), (m, board.BOARD_HALF_Y, hd), f"rim_x{sign:+d}"))
        geoms.append(_geom_box((0, sign * (inner_y + m), top_z), (inner_x, m, hd), f"rim_y{sign:+d}"))
    c = board.CELL_PITCH / 2
    for cell in board.CELL_NAMES:
        cx, cy = board.cell_center(cell)
        if cell not in board.SLOTS:
            geoms.append(_geom_box((cx, cy, top_z), (c, c, hd), f"cell_{cell}"))
            geoms.append(_decoration(cell, cx, cy))
            continue
        slot = board.SLOTS[cell]
        hx, hy = (slot.half_x, slot.half_y)
        for sign in (-1, 1):
            geoms.append(_geom_box((cx + sign * (hx + (c - hx) / 2), cy, top_z), ((c - hx) / 2, c, hd), f"{cell}_fx{sign:+d}"))
            geoms.append(_geom_box((cx, cy + sign * (hy + (c - hy) / 2), top_z), (hx, (c - hy) / 2, hd), f"{cell}_fy{sign:+d}"))
        if slot.kind == "disc":
            geoms.extend(_ring(cell, cx, cy, slot.radius, top_z, hd))
    return geoms


def _ring(cell: str, cx: float, cy: float, r: float, z: float, hd: float, n: int = 16) -> list[dict]:
    """Boxes around a round hole: a regular n-gon with inradius ``r`` filling the square opening."""
    width = r * (math.sqrt(2) - 1) + 0.004
    outer = r + width
    half_t = outer * math.tan(math.pi / n)
    out = []
    for i in range(n):
        th = 2 * math.pi * i / n
        loc = (cx + (r + width / 2) * math.cos(th), cy + (r + width / 2) * math.sin(th), z)
        quat = (math.cos(th / 2), 0.0, 0.0, math.sin(th / 2))
        out.append(_geom_box(loc, (width / 2, half_t, hd), f"{cell}_ring{i}", quat=quat))
    return out


def _decoration(cell: str, cx: float, cy: float) -> dict:
    """A flat coloured outline of the seated piece on a filled cell (visual only)."""
    z = board.BOARD_HEIGHT + 0.0004
    colour = (0.55, 0.42, 0.3, 1.0)
    if cell in ("oval", "hexagon"):
        return {"type": "cylinder", "size": [0.03, 0.0004], "loc": [cx, cy, z], "name": f"deco_{cell}", "rgba": colour, "kind": "visual", "quat": None}
    quat = (math.cos(math.pi / 8), 0.0, 0.0, math.sin(math.pi / 8)) if cell in ("star", "heart") else None
    return _geom_box((cx, cy, z), (0.025, 0.025, 0.0004), f"deco_{cell}", rgba=colour, kind="visual", quat=quat)


def _composite(robosuite_objects, name: str, geoms: list[dict], joints, z_shift: float, half_z: float, frictions=None, condims=None, density: float = 700.0):
    """A robosuite CompositeObject from geom dicts, located about the object's centre."""
    locations = [[g["loc"][0], g["loc"][1], g["loc"][2] - z_shift] for g in geoms]
    sizes = [g["size"] for g in geoms]
    extent = max(max(abs(loc[0]), abs(loc[1])) + max(size[:2]) for loc, size in zip(locations, sizes))
    return robosuite_objects.CompositeObject(
        name=name,
        total_size=[extent, extent, half_z],
        geom_types=[g["type"] for g in geoms],
        geom_sizes=sizes,
        geom_locations=locations,
        geom_quats=[g["quat"] or (1, 0, 0, 0) for g in geoms],
        geom_names=[g["name"] for g in geoms],
        geom_rgbas=[g["rgba"] for g in geoms],
        geom_frictions=frictions,
        geom_condims=condims,
        obj_types=[g["kind"] for g in geoms],
        locations_relative_to_center=True,
        joints=joints,
        density=density,
        solref=(0.01, 1.0),
        solimp=(0.95, 0.99, 0.001),
    )


def piece_geoms(shape: str) -> list[dict]:
    """The piece body (flat) and its knob, in the piece frame (origin at the bottom centre)."""
    spec = board.PIECES[shape]
    ht = board.PIECE_THICKNESS / 2
    if spec.kind == "disc":
        base = {"type": "cylinder", "size": [spec.radius, ht], "loc": [0, 0, ht]}
    else:
        base = {"type": "box", "size": [spec.half_x, spec.half_y, ht], "loc": [0, 0, ht]}
    base.update(name="body", rgba=PIECE_RGBA[shape], kind="all", quat=None)
    knob = {
        "type": "cylinder",
        "size": [board.KNOB_RADIUS, board.KNOB_HEIGHT / 2],
        "loc": [0, 0, board.PIECE_THICKNESS + board.KNOB_HEIGHT / 2],
        "name": "knob",
        "rgba": (0.95, 0.85, 0.3, 1.0),
        "kind": "all",
        "quat": None,
    }
    return [base, knob]


PIECE_HALF_Z = (board.PIECE_THICKNESS + board.KNOB_HEIGHT) / 2
"""Half height of a piece; its body origin sits this far above its bottom face."""


def _build_env_class() -> type:
    import_robosuite()
    from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
    from robosuite.models import objects as rs_objects
    from robosuite.models.tasks import ManipulationTask

    class ShapeInsertionEnv(ManipulationEnv):
        """robosuite environment of the knob-puzzle board (true physics)."""

        def __init__(self, obstacle: bool = False, **kwargs):
            self.use_obstacle = obstacle
            super().__init__(**kwargs)

        def _load_model(self):
            super()._load_model()
            target = BOARD_ORIGIN + np.array([0.0, 0.0, board.BOARD_HEIGHT])
            arena = table_arena(
                self,
                {
                    "overhead": (target + np.array([0.0, 0.0, 0.80]), target, np.array([1.0, 0.0, 0.0]), 45),
                    "angled": (target + np.array([0.42, 0.0, 0.30]), target, np.array([0.0, 0.0, 1.0]), 50),
                },
            )

            half = board.BOARD_HEIGHT / 2
            geoms = board_geoms()
            wood = [BOARD_FRICTION] * len(geoms)
            self.board = _composite(rs_objects, "board", geoms, None, half, half, frictions=wood)
            self.board.get_obj().set("pos", " ".join(str(v) for v in BOARD_ORIGIN + [0, 0, half]))
            objects = [self.board]
            self.plugs = {}
            for shape, slot in board.SLOTS.items():
                cx, cy = board.cell_center(shape)
                hd = board.SLOT_DEPTH / 2
                if slot.kind == "disc":
                    geom = {"type": "cylinder", "size": [slot.radius - 0.0002, hd]}
                else:
                    geom = {"type": "box", "size": [slot.half_x - 0.0002, slot.half_y - 0.0002, hd]}
                geom.update(loc=[0, 0, 0], name="plug", rgba=PLUG_RGBA, kind="all", quat=None)
                plug = _composite(rs_objects, f"plug_{shape}", [geom], None, 0.0, hd, frictions=[BOARD_FRICTION])
                plug.get_obj().set("pos", f"{cx} {cy} {TABLE_TOP_Z + board.BASE_THICKNESS + hd}")
                self.plugs[shape] = plug
                objects.append(plug)
            self.pieces = {}
            for shape in board.SHAPES:
                piece = _composite(
                    rs_objects,
                    f"piece_{shape}",
                    piece_geoms(shape),
                    "default",
                    PIECE_HALF_Z,
                    PIECE_HALF_Z,
                    frictions=[(0.4, 0.005, 0.0001), KNOB_FRICTION],
                    condims=[3, 4],
                )
                self.pieces[shape] = piece
                objects.append(piece)
            self.obstacle = None
            if self.use_obstacle:
                sx, sy, sz = board.OBSTACLE_SIZE
                geom = {
                    "type": "box",
                    "size": [sx / 2, sy / 2, sz / 2],
                    "loc": [0, 0, 0],
                    "name": "box",
                    "rgba": (0.55, 0.55, 0.58, 1.0),
                    "kind": "all",
                    "quat": None,
                }
                self.obstacle = _composite(rs_objects, "obstacle", [geom], None, 0.0, sz / 2)
                self.obstacle.get_obj().set("pos", f"0.3 0.3 {TABLE_TOP_Z + board.BOARD_HEIGHT + sz / 2}")
                objects.append(self.obstacle)
            self.model = ManipulationTask(
                mujoco_arena=arena,
                mujoco_robots=[robot.robot_model for robot in self.robots],
                mujoco_objects=objects,
            )

        def _setup_references(self):
            super()._setup_references()
            model = self.sim.model
            self.piece_body_ids = {s: model.body_name2id(p.root_body) for s, p in self.pieces.items()}
            self.piece_joint = {s: p.joints[0] for s, p in self.pieces.items()}
            self.plug_geom_ids = {s: [model.geom_name2id(n) for n in p.contact_geoms] for s, p in self.plugs.items()}
            self.plug_visual_ids = {s: [model.geom_name2id(n) for n in p.visual_geoms] for s, p in self.plugs.items()}
            if self.obstacle is not None:
                self.obstacle_body_id = model.body_name2id(self.obstacle.root_body)
                self.obstacle_geom_ids = {model.geom_name2id(n) for n in self.obstacle.contact_geoms}
            names = [model.geom_id2name(i) or "" for i in range(model.ngeom)]
            self.robot_geom_ids = {i for i, n in enumerate(names) if n.startswith(("robot0_", "gripper0_"))}
            self.piece_geom_ids = {s: {model.geom_name2id(n) for n in p.contact_geoms} for s, p in self.pieces.items()}

        def reward(self, action=None):
            return 0.0

        def _check_success(self):
            return False

    return ShapeInsertionEnv


@functools.cache
def env_class() -> type:
    """The robosuite environment class (built on first use, registered with robosuite)."""
    return _build_env_class()


class ShapeInsertionTask(Task):
    """Knob-puzzle shape insertion, 21 trials, optionally with the obstacle."""

    def __init__(self, config: TaskConfig | None = None, spec=None) -> None:
        self.trials = board.trials()
        self.trial: board.Trial | None = None
        self.placement: board.ObstaclePlacement | None = None
        self.hit_obstacle = False
        super().__init__(config, spec)

    def _make_env(self):
        return env_class()(obstacle=self.config.obstacle, **self._env_kwargs())

    def describe_trial(self, trial: int) -> str:
        t = self.trials[trial]
        return f"trial {t.index}: {t.shape} piece from the {t.start_cell} cell into the {t.goal_cell} slot"

    def target_key(self) -> str:
        return board.trial_objects(self.trial.index).target

    def close_range_keys(self) -> tuple[str, ...]:
        return (self.target_key(), f"piece/{self.trial.shape}")

    def held_object(self) -> tuple[str, float]:
        return board.trial_objects(self.trial.index).held

    # -- scene --------------------------------------------------------------------------
    def _configure_trial(self, trial: int, rng: np.random.Generator) -> None:
        env = self.env
        model = self.sim.model._model
        self.trial = self.trials[trial]
        self.hit_obstacle = False
        for shape in board.SHAPES:
            open_slot = shape == self.trial.goal_cell
            for gid in env.plug_geom_ids[shape]:
                model.geom_contype[gid] = 0 if open_slot else 1
                model.geom_conaffinity[gid] = 0 if open_slot else 1
            for gid in env.plug_visual_ids[shape]:
                model.geom_rgba[gid, 3] = 0.0 if open_slot else 1.0
        for shape in board.SHAPES:
            if shape == self.trial.shape:
                xy = board.cell_center(self.trial.start_cell) + rng.uniform(-START_JITTER_M, START_JITTER_M, 2)
                yaw = math.radians(rng.uniform(-START_YAW_JITTER_DEG, START_YAW_JITTER_DEG))
                z = board.BOARD_HEIGHT + PIECE_HALF_Z + 0.0005
            else:
                xy = np.array(PARK_POSITIONS[shape])
                yaw = 0.0
                z = PIECE_HALF_Z + 0.0005
            pos = BOARD_ORIGIN + np.array([xy[0], xy[1], z])
            x, y, zq, w = yaw_quat(yaw)
            self.sim.data.set_joint_qpos(env.piece_joint[shape], np.concatenate([pos, [w, x, y, zq]]))
        if env.obstacle is not None:
            self.placement = board.obstacle_placement(self.trial)
            cx, cy = self.placement.center_xy
            bid = env.obstacle_body_id
            model.body_pos[bid] = BOARD_ORIGIN + np.array([cx, cy, board.BOARD_HEIGHT + board.OBSTACLE_SIZE[2] / 2])
            yaw = self.placement.yaw
            model.body_quat[bid] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]

    def _after_step(self) -> None:
        if self.env.obstacle is None or self.hit_obstacle:
            return
        data = self.sim.data._data
        movers = self.env.robot_geom_ids | self.env.piece_geom_ids[self.trial.shape]
        obstacle = self.env.obstacle_geom_ids
        for i in range(data.ncon):
            g1, g2 = int(data.contact[i].geom1), int(data.contact[i].geom2)
            if (g1 in obstacle and g2 in movers) or (g2 in obstacle and g1 in movers):
                self.hit_obstacle = True
                return

    # -- true state ---------------------------------------------------------------------
    def board_pose(self) -> Pose:
        """The board frame in the world (fixed)."""
        return Pose.of(BOARD_ORIGIN)

    def slot_pose(self, shape: str) -> Pose:
        """True pose of a slot: its centre on the board surface."""
        cx, cy = board.cell_center(shape)
        return Pose.of(BOARD_ORIGIN + np.array([cx, cy, board.BOARD_HEIGHT]))

    def piece_pose(self, shape: str) -> Pose:
        """True pose of a piece's bottom-face centre."""
        body = self.body_pose(self.env.pieces[shape].root_body)
        bottom = body.position - body.rotation.apply([0.0, 0.0, PIECE_HALF_Z])
        return Pose.of(bottom, body.quat)

    def knob_pose(self, shape: str) -> Pose:
        """True pose of the top of a piece's knob."""
        piece = self.piece_pose(shape)
        top = piece.position + piece.rotation.apply([0.0, 0.0, board.PIECE_THICKNESS + board.KNOB_HEIGHT])
        return Pose.of(top, piece.quat)

    def obstacle_pose(self) -> Pose | None:
        """True pose of the obstacle's centre, or None without an obstacle."""
        if self.env.obstacle is None:
            return None
        return self.body_pose(self.env.obstacle.root_body)

    def true_objects(self) -> dict[str, Pose]:
        shape = self.trial.shape
        objects = {f"slot/{shape}": self.slot_pose(shape), f"piece/{shape}": self.piece_pose(shape)}
        obstacle = self.obstacle_pose()
        if obstacle is not None:
            objects["obstacle/box"] = obstacle
        return objects


def judge(task: ShapeInsertionTask) -> Outcome:
    """The outcome classifier of shape insertion (registered as the spec's ``outcome``)."""
    shape = task.trial.shape
    return classify_insertion(shape, task.piece_pose(shape), task.slot_pose(shape), task.board_pose(), task.hit_obstacle)
