"""The planner's approximate world: a separate MuJoCo model built from perceived poses.

This is the analogue of the paper's PyBullet scene (section IV-B): the Franka Panda with its
gripper (robosuite's own MJCF, so the kinematics are the robot's) and a few static boxes and
cylinders standing for the table, the board, the obstacle and the pieces, each placed at the
pose perception reports. The model is only ever used for kinematics and collision queries
(``mj_kinematics`` + ``mj_collision``); its dynamics are never stepped, and it never sees the
true simulation.

A grasped object is attached to the hand: its shapes become geoms of the hand body, at the
relative pose the planner expects at grasp time, and its world copy is switched off.

Collision rule: a contact counts when its signed distance is below the larger clearance of
its two geoms (a padding, e.g. around the obstacle, to absorb perception error), less a
touching tolerance of 0.1 mm so that objects resting on each other do not collide.
*Penetration* (used to predict contact) is a signed distance below minus that tolerance.

Usage::

    from patchdata.planning.world_model import Scene, Shape, WorldModel
    scene = Scene(static=(Shape.box("table", (0.4, 0.5, 0.025), Pose.of([0, 0, 0.775])),))
    world = WorldModel(scene)
    q = world.home
    world.in_collision(q)          # False
    world.grip_pose(q).position    # the grip site, world frame
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from patchdata.geometry import Pose, quat_wxyz
from patchdata.rotations import matrix_to_quat

ARM_DOF = 7
GRIP_SITE = "gripper0_right_grip_site"
HAND_BODY = "gripper0_right_right_gripper"
FINGER_OPEN = 0.04
"""Finger joint position of an open Panda gripper (each finger, metres)."""
TOUCH_TOL = 1e-4
"""Signed distances within this of zero count as touching, neither collision nor contact."""
DEFAULT_BASE_XPOS = (-0.56, 0.0, 0.0)
"""robosuite's Panda placement for a 0.8 m table (``base_xpos_offset['table'](0.8)``)."""

ROBOT, WORLD, HELD = 0, 1, 2
CATEGORY_NAMES = ("robot", "world", "held")


@dataclass(frozen=True)
class Shape:
    """A primitive collision shape: a box (half sizes) or a cylinder (radius, half height).

    ``pose`` is in the world for static shapes and in the object frame for object parts.
    ``clearance`` pads the shape: anything closer than this counts as a collision.
    """

    name: str
    kind: str
    size: tuple[float, ...]
    pose: Pose = field(default_factory=lambda: Pose.of([0.0, 0.0, 0.0]))
    clearance: float = 0.0

    def __post_init__(self) -> None:
        expected = {"box": 3, "cylinder": 2}
        if self.kind not in expected:
            raise ValueError(f"shape kind must be 'box' or 'cylinder', got {self.kind!r}")
        if len(self.size) != expected[self.kind]:
            raise ValueError(f"a {self.kind} needs {expected[self.kind]} sizes, got {self.size}")

    @classmethod
    def box(cls, name: str, half: tuple[float, float, float], pose: Pose, clearance: float = 0.0) -> "Shape":
        """A box with half sizes ``half``."""
        return cls(name, "box", tuple(float(v) for v in half), pose, clearance)

    @classmethod
    def cylinder(cls, name: str, radius: float, half_height: float, pose: Pose, clearance: float = 0.0) -> "Shape":
        """A z-aligned cylinder."""
        return cls(name, "cylinder", (float(radius), float(half_height)), pose, clearance)


@dataclass(frozen=True)
class ObjectModel:
    """A graspable object: shapes in its own frame and its perceived pose in the world."""

    name: str
    pose: Pose
    parts: tuple[Shape, ...]


@dataclass(frozen=True)
class Scene:
    """Everything the approximate model contains besides the robot."""

    static: tuple[Shape, ...] = ()
    objects: tuple[ObjectModel, ...] = ()
    base_xpos: tuple[float, float, float] = DEFAULT_BASE_XPOS

    def object(self, name: str) -> ObjectModel:
        """The object called ``name``."""
        for obj in self.objects:
            if obj.name == name:
                return obj
        raise KeyError(f"scene has no object {name!r}; objects: {[o.name for o in self.objects]}")


@dataclass(frozen=True)
class Contact:
    """One contact the model found: geom names, their categories and the signed distance."""

    geom1: str
    geom2: str
    category1: str
    category2: str
    dist: float


@functools.lru_cache(maxsize=4)
def robot_xml(base_xpos: tuple[float, float, float] = DEFAULT_BASE_XPOS) -> str:
    """MJCF of robosuite's Panda with its mount and gripper, built as robosuite builds it."""
    from patchdata._runtime import import_robosuite

    import_robosuite()
    from robosuite.models.bases import robot_base_factory
    from robosuite.models.grippers import gripper_factory
    from robosuite.models.robots import create_robot

    robot = create_robot("Panda", idn=0)
    robot.add_base(base=robot_base_factory(robot.default_base, idn=0))
    robot.update_joints()
    robot.update_actuators()
    gripper = gripper_factory(robot.default_gripper["right"], idn="0_right")
    robot.add_gripper(gripper, robot.eef_name["right"])
    robot.set_base_xpos(np.array(base_xpos))
    return robot.get_xml()


@functools.lru_cache(maxsize=1)
def panda_home() -> np.ndarray:
    """robosuite's initial Panda joint configuration (the tasks start there)."""
    return np.array([0.0, np.pi / 16.0, 0.0, -np.pi / 2.0 - np.pi / 3.0, 0.0, np.pi - 0.2, np.pi / 4])


def _add_shape(body, shape: Shape, name: str, contype: int, conaffinity: int) -> None:
    geom = body.add_geom()
    geom.name = name
    geom.type = mujoco.mjtGeom.mjGEOM_BOX if shape.kind == "box" else mujoco.mjtGeom.mjGEOM_CYLINDER
    size = list(shape.size) + [0.0] * (3 - len(shape.size))
    geom.size = size
    geom.pos = list(shape.pose.pos)
    geom.quat = list(quat_wxyz(np.array(shape.pose.quat)))
    geom.contype = contype
    geom.conaffinity = conaffinity
    geom.margin = shape.clearance
    geom.rgba = [0.6, 0.6, 0.6, 1.0]


class WorldModel:
    """Kinematics and collision queries on the approximate scene (never steps dynamics)."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        spec = mujoco.MjSpec.from_string(robot_xml(tuple(scene.base_xpos)))
        # Contact bits: robot (1, 1); world (1, 3); held (2, 0). Robot and held geoms touch
        # the world; held geoms never touch the robot; world geoms share body 0 (no pairs).
        for geom in spec.geoms:
            if geom.contype or geom.conaffinity:
                geom.contype, geom.conaffinity = 1, 1
        for geom in spec.geoms:
            if geom.name.startswith("fixed_mount0"):
                geom.contype, geom.conaffinity = 0, 0
        world = spec.worldbody
        for shape in scene.static:
            _add_shape(world, shape, f"static/{shape.name}", 1, 3)
        hand = spec.body(HAND_BODY)
        # Each object is a static body of its own (moved by setting its body pose, which keeps
        # MuJoCo's per-body bounding volumes valid) and has a twin body in the hand that
        # stands for it once grasped. Geom bits are set to their active values for the
        # compiler and switched at run time.
        for obj in scene.objects:
            body = world.add_body()
            body.name = f"object/{obj.name}"
            body.pos = list(obj.pose.pos)
            body.quat = list(quat_wxyz(np.array(obj.pose.quat)))
            twin = hand.add_body()
            twin.name = f"held/{obj.name}"
            for part in obj.parts:
                _add_shape(body, part, f"object/{obj.name}/{part.name}", 1, 3)
                _add_shape(twin, part, f"held/{obj.name}/{part.name}", 2, 0)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.site_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, GRIP_SITE)
        self.hand_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, HAND_BODY)
        self.limits = np.array(m.jnt_range[:ARM_DOF])
        self.home = panda_home()
        names = [m.geom(i).name for i in range(m.ngeom)]
        self.geom_names = names
        self.category = np.full(m.ngeom, ROBOT, dtype=int)
        self._object_geoms: dict[str, list[int]] = {}
        self._held_geoms: dict[str, list[int]] = {}
        for i, name in enumerate(names):
            if name.startswith(("static/", "object/")):
                self.category[i] = WORLD
            elif name.startswith("held/"):
                self.category[i] = HELD
            if name.startswith("object/"):
                self._object_geoms.setdefault(name.split("/")[1], []).append(i)
            if name.startswith("held/"):
                self._held_geoms.setdefault(name.split("/")[1], []).append(i)
        self._object_body = {o.name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"object/{o.name}") for o in scene.objects}
        self._held_body = {o.name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"held/{o.name}") for o in scene.objects}
        self.held: str | None = None
        self.held_in_grip: Pose | None = None
        self.fingers = FINGER_OPEN
        self.n_checks = 0
        self._jacp: np.ndarray | None = None
        self._jacr: np.ndarray | None = None
        self.reset_objects()

    # -- configuration -------------------------------------------------------------------
    def set_config(self, q: np.ndarray) -> None:
        """Put the arm at ``q`` (7 joints) with the current finger opening; runs kinematics."""
        d = self.data
        d.qpos[:ARM_DOF] = q
        d.qpos[ARM_DOF] = self.fingers
        d.qpos[ARM_DOF + 1] = -self.fingers
        mujoco.mj_kinematics(self.model, d)

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        """Whether ``q`` lies inside the joint limits."""
        return bool(np.all(q >= self.limits[:, 0] - tol) and np.all(q <= self.limits[:, 1] + tol))

    def grip_pose(self, q: np.ndarray) -> Pose:
        """Forward kinematics of the grip site (the task's end-effector pose)."""
        self.set_config(q)
        return self._site_pose()

    def _site_pose(self) -> Pose:
        d = self.data
        mat = np.array(d.site_xmat[self.site_id]).reshape(3, 3)
        return Pose.of(np.array(d.site_xpos[self.site_id]), matrix_to_quat(mat))

    def site_jacobian(self, q: np.ndarray) -> tuple[Pose, np.ndarray]:
        """Grip-site pose and its 6 x 7 Jacobian (linear rows first) at ``q``."""
        self.set_config(q)
        mujoco.mj_comPos(self.model, self.data)
        jacp = np.zeros((3, self.model.nv))
        jacr = np.zeros((3, self.model.nv))
        mujoco.mj_jacSite(self.model, self.data, jacp, jacr, self.site_id)
        return self._site_pose(), np.vstack([jacp[:, :ARM_DOF], jacr[:, :ARM_DOF]])

    def site_jacobian_into(self, q: np.ndarray, jac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`site_jacobian` writing the Jacobian into ``jac`` (6 x 7); returns the grip
        site's position and quaternion (the same numbers, without building a :class:`Pose`)."""
        self.set_config(q)
        mujoco.mj_comPos(self.model, self.data)
        if self._jacp is None:
            self._jacp = np.zeros((3, self.model.nv))
            self._jacr = np.zeros((3, self.model.nv))
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.site_id)
        jac[:3] = self._jacp[:, :ARM_DOF]
        jac[3:] = self._jacr[:, :ARM_DOF]
        d = self.data
        return np.array(d.site_xpos[self.site_id]), matrix_to_quat(np.array(d.site_xmat[self.site_id]).reshape(3, 3))

    # -- collisions ----------------------------------------------------------------------
    def _collide(self, q: np.ndarray) -> None:
        self.set_config(q)
        mujoco.mj_collision(self.model, self.data)
        self.n_checks += 1

    def in_collision(self, q: np.ndarray) -> bool:
        """Whether the robot or the held object collides (clearances included) at ``q``."""
        self._collide(q)
        n = self.data.ncon
        if n == 0:
            return False
        con = self.data.contact
        return bool(np.any(con.dist[:n] < con.includemargin[:n] - TOUCH_TOL))

    def contacts(self, q: np.ndarray, penetrating_only: bool = False) -> list[Contact]:
        """The contacts at ``q`` that count as collisions (or, optionally, as penetration)."""
        self._collide(q)
        out = []
        con = self.data.contact
        for i in range(self.data.ncon):
            dist = float(con.dist[i])
            limit = -TOUCH_TOL if penetrating_only else float(con.includemargin[i]) - TOUCH_TOL
            if dist < limit:
                g1, g2 = (int(g) for g in con.geom[i])
                out.append(Contact(self.geom_names[g1], self.geom_names[g2], CATEGORY_NAMES[self.category[g1]], CATEGORY_NAMES[self.category[g2]], dist))
        return out

    def penetrates(self, q: np.ndarray) -> bool:
        """Whether the robot or held object would penetrate an object at ``q`` (predicted contact)."""
        self._collide(q)
        n = self.data.ncon
        return bool(n and np.any(self.data.contact.dist[:n] < -TOUCH_TOL))

    # -- grasping ------------------------------------------------------------------------
    def _set_bits(self, geoms: list[int], contype: int, conaffinity: int) -> None:
        for gid in geoms:
            self.model.geom_contype[gid] = contype
            self.model.geom_conaffinity[gid] = conaffinity

    def _place_object(self, name: str, pose: Pose) -> None:
        bid = self._object_body[name]
        self.model.body_pos[bid] = pose.position
        self.model.body_quat[bid] = quat_wxyz(np.array(pose.quat))

    def set_static_enabled(self, name: str, enabled: bool) -> None:
        """Switch collisions of a static shape on or off (a padding used only in some phases)."""
        gid = self.geom_names.index(f"static/{name}")
        self._set_bits([gid], 1, 3) if enabled else self._set_bits([gid], 0, 0)

    def has_static(self, name: str) -> bool:
        """Whether the scene has a static shape called ``name``."""
        return f"static/{name}" in self.geom_names

    def set_part_enabled(self, name: str, part: str, enabled: bool) -> None:
        """Switch collisions of one part of an object in the world on or off (the part of a
        door handle the hand holds, for instance)."""
        gid = self.geom_names.index(f"object/{name}/{part}")
        self._set_bits([gid], 1, 3) if enabled else self._set_bits([gid], 0, 0)

    def set_object_pose(self, name: str, pose: Pose) -> None:
        """Move object ``name`` (not held) to ``pose``, e.g. a door turned about its hinge."""
        if name == self.held:
            raise RuntimeError(f"{name!r} is held; it moves with the hand")
        self._place_object(name, pose)

    def attach(self, name: str, grip: Pose, fingers: float) -> None:
        """Attach object ``name`` to the hand, at its scene pose relative to the grip pose ``grip``.

        The object's world copy is switched off and the fingers close to ``fingers``.
        """
        if self.held is not None:
            raise RuntimeError(f"already holding {self.held!r}")
        obj = self.scene.object(name)
        self.set_config(self.home)
        d = self.data
        hand = Pose.of(np.array(d.xpos[self.hand_id]), Rotation.from_matrix(np.array(d.xmat[self.hand_id]).reshape(3, 3)).as_quat())
        site_in_hand = compose(inverse(hand), self._site_pose())
        obj_in_grip = compose(inverse(grip), obj.pose)
        obj_in_hand = compose(site_in_hand, obj_in_grip)
        bid = self._held_body[name]
        self.model.body_pos[bid] = obj_in_hand.position
        self.model.body_quat[bid] = quat_wxyz(np.array(obj_in_hand.quat))
        self._set_bits(self._object_geoms[name], 0, 0)
        self._set_bits(self._held_geoms[name], 2, 0)
        self.held = name
        self.held_in_grip = obj_in_grip
        self.fingers = fingers

    def detach(self, q: np.ndarray) -> Pose | None:
        """Release the held object where the hand holds it at ``q``; returns where it was left."""
        if self.held is None:
            return None
        placed = compose(self.grip_pose(q), self.held_in_grip)
        self._place_object(self.held, placed)
        self._set_bits(self._held_geoms[self.held], 0, 0)
        self._set_bits(self._object_geoms[self.held], 1, 3)
        self.held = None
        self.held_in_grip = None
        self.fingers = FINGER_OPEN
        return placed

    def reset_objects(self) -> None:
        """Drop whatever is held and put every object back at its scene pose."""
        for obj in self.scene.objects:
            self._place_object(obj.name, obj.pose)
            self._set_bits(self._held_geoms[obj.name], 0, 0)
            self._set_bits(self._object_geoms[obj.name], 1, 3)
        self.held = None
        self.held_in_grip = None
        self.fingers = FINGER_OPEN

    def held_pose(self, q: np.ndarray) -> Pose | None:
        """World pose of the held object's frame at ``q`` (None when nothing is held)."""
        if self.held is None:
            return None
        return compose(self.grip_pose(q), self.held_in_grip)


def compose(a: Pose, b: Pose) -> Pose:
    """The pose ``a * b`` (``b`` expressed in ``a``'s frame, mapped to the world)."""
    rot = a.rotation * b.rotation
    return Pose.of(a.rotation.apply(b.position) + a.position, rot.as_quat())


def inverse(a: Pose) -> Pose:
    """The inverse of a rigid transform."""
    inv = a.rotation.inv()
    return Pose.of(-inv.apply(a.position), inv.as_quat())
