"""The ``door-opening`` task: a Franka Panda pulls a hinged door open by its handle.

Physics (DESIGN section 3, paper section V-C): a 42 x 50 cm door panel hangs on a vertical
hinge in a fixed frame standing on the table, at the robot's front left with its front face
towards the robot's midline. It has no latch; the hinge has viscous damping and dry
friction, so the door stays where it is left. The handle is near the robot, the hinge on the
far side; pulling the handle along its arc opens the door towards the robot's midline, and
the task succeeds once the door is open past :data:`SUCCESS_ANGLE`.

The true door carries a decorative lever handle: a neck standing off a round rosette, then a
lever that droops along a circular arc and ends in an upward curl with a ball tip, built
from capsule segments. Its curvature means a parallel-jaw grasp meets the lever tilted and
off the straight line a simple model predicts. The planner's model of the door
(:func:`planner_handle_model`) has a plain rectangular bar instead; both hang off the same
handle frame, which is what perception reports (``"handle/door"``).

Arm control: robosuite's stiff operational-space controller while the gripper is open, and
a Franka-like Cartesian impedance (:data:`HOLDING_IMPEDANCE`, 200 N/m and 20 N m/rad, see
:mod:`patchdata.tasks.impedance`) while the gripper holds the handle, so that the door's
hinge, not the arm, decides the path the hand takes while pulling (docs/tasks-door.md).

Frames (all lengths in metres):

* door frame -- on the hinge axis at table height; x along the door's back-face normal,
  y along the panel from the hinge to the free edge, z up. A trial places this frame
  (hinge position and yaw); nominally x is world +y and y is world -x.
* handle frame -- at the centre of the rosette on the door's front face; x out of the
  door's front face, y along the lever (towards the hinge), z up.
  The hinge angle is a positive rotation about +z of the door frame.

Usage::

    from patchdata.tasks import make
    from patchdata.tasks.door_opening import planner_handle_model
    task = make("door-opening")
    obs = task.reset(trial=0, seed=0)
    handle = obs.objects["handle/door"]  # perceived handle frame
    task.outcome()                       # Outcome(outcome='failure', reason='door_closed', ...)
    model = planner_handle_model()       # what the planner believes the door is
    grasp = model.grasp_pose(handle)     # planned grasp on the bar, world frame
    goal = model.opened(grasp, handle, model.open_angle)  # end of the SE(3) arc
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from patchdata._runtime import import_robosuite
from patchdata.geometry import Pose
from patchdata.tasks.base import TABLE_TOP_Z, Observation, Task, TaskConfig, table_arena
from patchdata.tasks.impedance import FRANKA_EXAMPLE, CartesianImpedance, ImpedanceSwitch
from patchdata.tasks.outcome import Outcome, classify_door
from patchdata.tasks.registry import TrialObjects


# -- door -----------------------------------------------------------------------------
DOOR_WIDTH = 0.42
"""Hinge axis to free edge of the panel."""
DOOR_HEIGHT = 0.50
DOOR_THICKNESS = 0.025
DOOR_BOTTOM_GAP = 0.01
"""Gap between the table and the panel's bottom edge."""
HINGE_DAMPING = 1.0
"""Viscous hinge damping, N m s / rad."""
HINGE_FRICTION = 0.5
"""Dry hinge friction (MuJoCo frictionloss), N m: about 1.6 N at the handle."""
HINGE_ARMATURE = 0.01
HINGE_RANGE = (0.0, math.radians(100.0))
"""Hinge limits: the lower one is the door stop (the door cannot swing through its frame)."""
SUCCESS_ANGLE = math.radians(25.0)
"""The door counts as open past 25 degrees: the free edge has then moved 18 cm, a gap a
person would walk a hand through, and well beyond what bumping the handle produces."""
PLAN_OPEN_ANGLE = math.radians(40.0)
"""The angle a plan should open the door to: the success angle plus a margin for the lag of
a compliant arm and for hinge estimates that are a few millimetres off."""

# -- handle (true) ----------------------------------------------------------------------
HANDLE_FROM_HINGE = 0.37
"""Distance of the rosette centre from the hinge axis, along the panel."""
HANDLE_HEIGHT = 0.21
"""Height of the rosette centre above the panel's bottom edge (1.02 m above the floor)."""
HANDLE_STANDOFF = 0.055
"""Distance of the lever's axis in front of the door's front face."""
ROSETTE_RADIUS = 0.026
ROSETTE_HALF_THICKNESS = 0.005
NECK_RADIUS = 0.009
LEVER_RADIUS = 0.008
LEVER_ARC_RADIUS = 0.16
"""Radius of the lever's main, drooping arc."""
LEVER_ARC_ANGLE = math.radians(35.0)
"""Angle the main arc turns through (starting horizontal, bending down)."""
CURL_RADIUS = 0.03
CURL_END_ANGLE = math.radians(45.0)
"""Tangent angle at the end of the upward tip curl (above horizontal)."""
KNOB_RADIUS = 0.011
LEVER_DIAMETER = 2 * LEVER_RADIUS
GRASP_DEPTH = 0.01
"""How far past the handle's axis (towards the door) a grasp puts the grip site. The Panda's
finger pads sit 4 mm behind the grip site, so the bar then lies just palm-side of the pads'
centres: a perception error of a centimetre along the approach still leaves it between them."""
ARC_SEGMENTS = 6
CURL_SEGMENTS = 4

# -- arm control while holding --------------------------------------------------------
HOLDING_IMPEDANCE = FRANKA_EXAMPLE
"""Cartesian impedance of the arm while the gripper holds (or closes on) the handle:
Franka's example controller's defaults, 200 N/m and 20 N m/rad (docs/tasks-door.md)."""
RELEASED_WIDTH_M = 0.04
"""Finger opening beyond which an opening gripper has let go of the 16 mm lever (12 mm of
clearance on each side); until then the arm stays compliant."""

# -- placement --------------------------------------------------------------------------
NOMINAL_HINGE_XY = (0.15, 0.32)
"""World position of the hinge axis in the nominal placement (the robot base is at x = -0.56)."""
NOMINAL_YAW = math.pi / 2
"""Door-frame yaw of the nominal placement: the door stands at the robot's front left, its
front face towards the robot's midline (-y), the free edge and the handle towards the robot,
the hinge away from it. The hand reaches the handle pointing sideways (+y), a tilt of 90
degrees from its start pointing down; robosuite's Door task also puts its door beside the
arm. A handle straight ahead cannot be approached horizontally by a Panda without flipping
its wrist to a joint limit (joint 6 would need more than its 3.75 rad)."""
SEED_JITTER_M = 0.003
SEED_YAW_JITTER_DEG = 1.0

WOOD = (0.55, 0.36, 0.22, 1.0)
FRAME_RGBA = (0.86, 0.84, 0.78, 1.0)
BRASS = (0.85, 0.68, 0.3, 1.0)
HINGE_RGBA = (0.35, 0.35, 0.38, 1.0)


HANDLE_KEY = "handle/door"
"""The perceived handle frame: every door trial's target."""


def trial_objects(trial: int) -> TrialObjects:
    """The perceived objects of ``trial``: the handle (nothing is carried)."""
    return TrialObjects(HANDLE_KEY, None)


@dataclass(frozen=True)
class DoorPlacement:
    """Where a trial puts the door: hinge offset from the nominal place and a yaw."""

    dx: float
    dy: float
    yaw_deg: float

    def hinge_xy(self) -> np.ndarray:
        """World (x, y) of the hinge axis."""
        return np.array(NOMINAL_HINGE_XY) + np.array([self.dx, self.dy])


TRIAL_PLACEMENTS: tuple[DoorPlacement, ...] = (
    DoorPlacement(0.0, 0.0, 0.0),
    DoorPlacement(0.02, 0.0, 0.0),
    DoorPlacement(-0.02, 0.0, 0.0),
    DoorPlacement(0.0, 0.03, 0.0),
    DoorPlacement(0.0, -0.03, 0.0),
    DoorPlacement(0.0, 0.0, 6.0),
    DoorPlacement(0.0, 0.0, -6.0),
    DoorPlacement(0.015, 0.02, 4.0),
    DoorPlacement(-0.015, -0.02, -4.0),
    DoorPlacement(0.01, -0.025, 8.0),
)
"""The 10 trials: small, fixed offsets of the hinge position (metres, world frame) and of the
door's yaw (degrees, added to :data:`NOMINAL_YAW`; positive turns door and frame
counter-clockwise seen from above, the handle towards the robot's midline)."""


def _compose(a: Pose, b: Pose) -> Pose:
    """Chain two poses: ``b`` is given relative to ``a``; the result is in ``a``'s reference frame."""
    return Pose.of(a.position + a.rotation.apply(b.position), (a.rotation * b.rotation).as_quat())


def rotate_about_axis(pose: Pose, point: np.ndarray, axis: np.ndarray, angle: float) -> Pose:
    """``pose`` turned by ``angle`` radians about the line through ``point`` along ``axis``."""
    axis = np.asarray(axis, dtype=float)
    turn = Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle)
    pos = np.asarray(point, float) + turn.apply(pose.position - np.asarray(point, float))
    return Pose.of(pos, (turn * pose.rotation).as_quat())


HANDLE_IN_DOOR = Pose.of(
    (-DOOR_THICKNESS / 2, HANDLE_FROM_HINGE, DOOR_BOTTOM_GAP + HANDLE_HEIGHT),
    Rotation.from_euler("z", math.pi).as_quat(),
)
"""The handle frame in the door frame (rosette centre on the front face)."""

GRASP_ROTATION_IN_HANDLE = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
"""Grip-site axes of a horizontal grasp, in the handle frame: approach (site z) into the
door (-x), fingers closing vertically (site x = +z), site y along the lever."""


# -- true handle geometry -----------------------------------------------------------------
def lever_centerline() -> np.ndarray:
    """Points (handle frame) along the true lever's axis, from the neck to the curl's tip.

    The lever runs in the plane x = :data:`HANDLE_STANDOFF`: a circular arc that starts
    horizontal and droops by :data:`LEVER_ARC_ANGLE`, then an upward curl.
    """
    r = LEVER_ARC_RADIUS
    points = []
    for phi in np.linspace(0.0, LEVER_ARC_ANGLE, ARC_SEGMENTS + 1):
        points.append((HANDLE_STANDOFF, r * math.sin(phi), -r * (1.0 - math.cos(phi))))
    end = np.array(points[-1][1:])
    normal = np.array([math.sin(LEVER_ARC_ANGLE), math.cos(LEVER_ARC_ANGLE)])
    centre = end + CURL_RADIUS * normal
    for psi in np.linspace(-LEVER_ARC_ANGLE, CURL_END_ANGLE, CURL_SEGMENTS + 1)[1:]:
        y, z = centre + CURL_RADIUS * np.array([math.sin(psi), -math.cos(psi)])
        points.append((HANDLE_STANDOFF, y, z))
    return np.array(points)


def lever_point(y: float) -> tuple[np.ndarray, float]:
    """The point on the true lever's main arc at distance ``y`` along the handle frame's
    y axis, and the lever's downward tilt there (radians)."""
    if not 0.0 <= y <= LEVER_ARC_RADIUS * math.sin(LEVER_ARC_ANGLE):
        raise ValueError(f"y = {y} is not on the lever's main arc")
    phi = math.asin(y / LEVER_ARC_RADIUS)
    return np.array([HANDLE_STANDOFF, y, -LEVER_ARC_RADIUS * (1.0 - math.cos(phi))]), phi


def _capsule(a: np.ndarray, b: np.ndarray, radius: float, name: str, rgba: tuple = BRASS) -> dict:
    """A capsule geom dict from ``a`` to ``b`` (MuJoCo capsules lie along their local z)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    direction = (b - a) / np.linalg.norm(b - a)
    rot, _ = Rotation.align_vectors([direction], [[0.0, 0.0, 1.0]])
    x, y, z, w = rot.as_quat()
    return {
        "type": "capsule",
        "size": [radius, float(np.linalg.norm(b - a) / 2)],
        "loc": list((a + b) / 2),
        "quat": (w, x, y, z),
        "name": name,
        "rgba": rgba,
        "kind": "all",
    }


def true_handle_geoms() -> list[dict]:
    """Geoms of the true, curved handle in the handle frame (rosette, neck, lever, knob)."""
    along_x = Rotation.from_euler("y", math.pi / 2).as_quat()
    geoms = [
        {
            "type": "cylinder",
            "size": [ROSETTE_RADIUS, ROSETTE_HALF_THICKNESS],
            "loc": [ROSETTE_HALF_THICKNESS, 0.0, 0.0],
            "quat": (along_x[3], along_x[0], along_x[1], along_x[2]),
            "name": "rosette",
            "rgba": BRASS,
            "kind": "all",
        },
        _capsule([2 * ROSETTE_HALF_THICKNESS, 0.0, 0.0], [HANDLE_STANDOFF, 0.0, 0.0], NECK_RADIUS, "neck"),
    ]
    points = lever_centerline()
    for i, (a, b) in enumerate(zip(points[:-1], points[1:])):
        geoms.append(_capsule(a, b, LEVER_RADIUS, f"lever{i}"))
    geoms.append({"type": "sphere", "size": [KNOB_RADIUS], "loc": list(points[-1]), "quat": None, "name": "knob", "rgba": BRASS, "kind": "all"})
    return geoms


def true_grasp_in_handle() -> Pose:
    """A grasp on the true lever (handle frame), for scripted experts: at the same place
    along the lever as the planner's, :data:`GRASP_DEPTH` past the lever's axis, turned
    with the drooping lever so that the fingers close square across it."""
    y = planner_handle_model().grasp_in_handle.pos[1]
    point, tilt = lever_point(y)
    point = point - np.array([GRASP_DEPTH, 0.0, 0.0])
    rot = Rotation.from_euler("x", -tilt) * Rotation.from_matrix(GRASP_ROTATION_IN_HANDLE)
    return Pose.of(point, rot.as_quat())


# -- the planner's model --------------------------------------------------------------------
@dataclass(frozen=True)
class PlannerHandleModel:
    """The planner's description of the door: a plain rectangular bar handle (pure data).

    Every pose is given in the handle frame (the frame perception reports as
    ``"handle/door"``); the helpers map them through a (perceived) handle pose. Sizes are
    box half sizes along the axes of the box's own pose.
    """

    bar_half_size: tuple[float, float, float]
    bar_in_handle: Pose
    neck_half_size: tuple[float, float, float]
    neck_in_handle: Pose
    panel_half_size: tuple[float, float, float]
    panel_in_handle: Pose
    grasp_in_handle: Pose
    """Grip-site pose of the planned grasp: the middle of the bar, horizontal approach."""
    hinge_point_in_handle: tuple[float, float, float]
    """A point on the hinge axis (at the handle's height)."""
    hinge_axis_in_handle: tuple[float, float, float]
    """Unit hinge axis; a positive rotation about it opens the door."""
    open_angle: float = PLAN_OPEN_ANGLE

    def grasp_pose(self, handle: Pose) -> Pose:
        """World grip-site pose of the planned grasp."""
        return _compose(handle, self.grasp_in_handle)

    def hinge(self, handle: Pose) -> tuple[np.ndarray, np.ndarray]:
        """World (point, unit axis) of the hinge the model implies for ``handle``."""
        return handle.transform(np.array(self.hinge_point_in_handle))[0], handle.rotation.apply(self.hinge_axis_in_handle)

    def opened(self, pose: Pose, handle: Pose, angle: float) -> Pose:
        """``pose`` (world, attached to the door) after the door turns by ``angle`` about
        the hinge implied by ``handle``: the SE(3) arc a plan interpolates along."""
        point, axis = self.hinge(handle)
        return rotate_about_axis(pose, point, axis, angle)


def planner_handle_model() -> PlannerHandleModel:
    """The planner's door model: the true door and hinge, but a straight bar handle.

    The bar is the rectangular stand-in a simple CAD model would have: horizontal, as long as
    the true lever (neck to ball tip), 18 mm square, through the middle of the lever's
    height range, on a square neck at the rosette's height. The grasp is at the bar's
    middle, approaching horizontally into the door with the fingers closing vertically.
    """
    points = lever_centerline()
    y_start = -NECK_RADIUS
    y_tip = float(points[-1, 1]) + KNOB_RADIUS
    z_low = min(float(points[:, 2].min()) - LEVER_RADIUS, float(points[-1, 2]) - KNOB_RADIUS)
    z_high = NECK_RADIUS
    centre = (HANDLE_STANDOFF, (y_start + y_tip) / 2, (z_low + z_high) / 2)
    grasp_pos = (HANDLE_STANDOFF - GRASP_DEPTH, centre[1], centre[2])
    return PlannerHandleModel(
        bar_half_size=(0.009, (y_tip - y_start) / 2, 0.009),
        bar_in_handle=Pose.of(centre),
        neck_half_size=(HANDLE_STANDOFF / 2, NECK_RADIUS, NECK_RADIUS),
        neck_in_handle=Pose.of((HANDLE_STANDOFF / 2, 0.0, 0.0)),
        panel_half_size=(DOOR_THICKNESS / 2, DOOR_WIDTH / 2, DOOR_HEIGHT / 2),
        panel_in_handle=Pose.of((-DOOR_THICKNESS / 2, HANDLE_FROM_HINGE - DOOR_WIDTH / 2, DOOR_HEIGHT / 2 - HANDLE_HEIGHT)),
        grasp_in_handle=Pose.of(grasp_pos, Rotation.from_matrix(GRASP_ROTATION_IN_HANDLE).as_quat()),
        hinge_point_in_handle=(-DOOR_THICKNESS / 2, HANDLE_FROM_HINGE, 0.0),
        hinge_axis_in_handle=(0.0, 0.0, 1.0),
    )


# -- scene ---------------------------------------------------------------------------------
def _in_door(geom: dict, frame: Pose) -> dict:
    """A handle-frame geom dict moved into the door frame."""
    out = dict(geom)
    out["loc"] = list(frame.transform(np.array(geom["loc"]))[0])
    local = Rotation.identity() if geom["quat"] is None else Rotation.from_quat([*geom["quat"][1:], geom["quat"][0]])
    x, y, z, w = (frame.rotation * local).as_quat()
    out["quat"] = (w, x, y, z)
    return out


def _box(loc: tuple, half: tuple, name: str, rgba: tuple, kind: str = "all") -> dict:
    return {"type": "box", "size": list(half), "loc": list(loc), "quat": None, "name": name, "rgba": rgba, "kind": kind}


def door_geoms() -> list[dict]:
    """Geoms of the moving door (panel, hinge knuckles, true handle) in the door frame."""
    t, w, h, gap = DOOR_THICKNESS, DOOR_WIDTH, DOOR_HEIGHT, DOOR_BOTTOM_GAP
    geoms = [_box((0.0, w / 2, gap + h / 2), (t / 2, w / 2, h / 2), "panel", WOOD)]
    for i, z in enumerate((gap + 0.08, gap + h - 0.08)):
        geoms.append(
            {"type": "cylinder", "size": [0.009, 0.035], "loc": [-t / 2, 0.0, z], "quat": None, "name": f"knuckle{i}", "rgba": HINGE_RGBA, "kind": "visual"}
        )
    geoms.extend(_in_door(g, HANDLE_IN_DOOR) for g in true_handle_geoms())
    return geoms


def frame_geoms() -> list[dict]:
    """Geoms of the fixed door frame (two posts, a lintel, two feet) in the door frame."""
    w, h, gap = DOOR_WIDTH, DOOR_HEIGHT, DOOR_BOTTOM_GAP
    post = 0.03
    top = gap + h + 0.008
    half_depth = 0.03
    geoms = [
        _box((0.0, -0.02 - post / 2, (top + post) / 2), (half_depth, post / 2, (top + post) / 2), "post_hinge", FRAME_RGBA),
        _box((0.0, w + 0.006 + post / 2, (top + post) / 2), (half_depth, post / 2, (top + post) / 2), "post_free", FRAME_RGBA),
        _box((0.0, (w + 0.006 - 0.02) / 2, top + post / 2), (half_depth, (w + 0.026) / 2 + post, post / 2), "lintel", FRAME_RGBA),
    ]
    for name, y in (("foot_hinge", -0.02 - post / 2), ("foot_free", w + 0.006 + post / 2)):
        geoms.append(_box((0.03, y, 0.003), (0.09, post / 2 + 0.005, 0.003), name, FRAME_RGBA))
    return geoms


def _composite(rs_objects, name: str, geoms: list[dict], joints: list[dict] | None, density: float | list[float]):
    """A robosuite CompositeObject whose body origin is the door frame."""
    pts = np.array([g["loc"] for g in geoms])
    extent = np.abs(pts).max(axis=0) + 0.05
    return rs_objects.CompositeObject(
        name=name,
        total_size=list(extent),
        geom_types=[g["type"] for g in geoms],
        geom_sizes=[g["size"] for g in geoms],
        geom_locations=[list(g["loc"]) for g in geoms],
        geom_quats=[g["quat"] or (1, 0, 0, 0) for g in geoms],
        geom_names=[g["name"] for g in geoms],
        geom_rgbas=[g["rgba"] for g in geoms],
        obj_types=[g["kind"] for g in geoms],
        locations_relative_to_center=True,
        joints=joints,
        density=density,
        solref=(0.01, 1.0),
        solimp=(0.95, 0.99, 0.001),
    )


CAMERA_TARGET = np.array([-0.12, 0.17, 1.0])
"""Where both cameras look: between the handle and the arc it sweeps."""


def _build_env_class() -> type:
    import_robosuite()
    from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
    from robosuite.models import objects as rs_objects
    from robosuite.models.tasks import ManipulationTask

    class DoorOpeningEnv(ManipulationEnv):
        """robosuite environment of the hinged door with the curved handle (true physics)."""

        def _load_model(self):
            super()._load_model()
            arena = table_arena(
                self,
                {
                    "overhead": (CAMERA_TARGET + np.array([0.0, -0.05, 0.85]), CAMERA_TARGET, np.array([1.0, 0.0, 0.0]), 55),
                    "angled": (CAMERA_TARGET + np.array([0.5, -0.4, 0.35]), CAMERA_TARGET, np.array([0.0, 0.0, 1.0]), 50),
                },
            )

            geoms = door_geoms()
            densities = [600.0 if g["name"] == "panel" else 7800.0 if g["rgba"] == BRASS else 100.0 for g in geoms]
            hinge = {
                "name": "hinge",
                "type": "hinge",
                "pos": "0 0 0",
                "axis": "0 0 1",
                "limited": "true",
                "range": f"{HINGE_RANGE[0]} {HINGE_RANGE[1]}",
                "damping": str(HINGE_DAMPING),
                "frictionloss": str(HINGE_FRICTION),
                "armature": str(HINGE_ARMATURE),
            }
            self.door = _composite(rs_objects, "door", geoms, [hinge], densities)
            self.door_frame = _composite(rs_objects, "doorframe", frame_geoms(), None, 500.0)
            origin = f"{NOMINAL_HINGE_XY[0]} {NOMINAL_HINGE_XY[1]} {TABLE_TOP_Z}"
            for obj in (self.door, self.door_frame):
                obj.get_obj().set("pos", origin)
                obj.get_obj().set("quat", f"{math.cos(NOMINAL_YAW / 2)} 0 0 {math.sin(NOMINAL_YAW / 2)}")
            self.model = ManipulationTask(
                mujoco_arena=arena,
                mujoco_robots=[robot.robot_model for robot in self.robots],
                mujoco_objects=[self.door, self.door_frame],
            )

        def _setup_references(self):
            super()._setup_references()
            model = self.sim.model
            self.door_body_id = model.body_name2id(self.door.root_body)
            self.frame_body_id = model.body_name2id(self.door_frame.root_body)
            self.hinge_joint = self.door.joints[0]
            self.hinge_qpos_addr = model.get_joint_qpos_addr(self.hinge_joint)
            self.hinge_qvel_addr = model.get_joint_qvel_addr(self.hinge_joint)

        def reward(self, action=None):
            return 0.0

        def _check_success(self):
            return False

    return DoorOpeningEnv


@functools.cache
def env_class() -> type:
    """The robosuite environment class (built on first use, registered with robosuite)."""
    return _build_env_class()


class DoorOpeningTask(Task):
    """Open the hinged door by its curved handle; 10 trials of door placement.

    The arm runs robosuite's stiff OSC while the gripper is open and the compliant
    :data:`HOLDING_IMPEDANCE` while the gripper is commanded closed or has not yet let go of
    the lever (finger opening below :data:`RELEASED_WIDTH_M`): the door is pulled the way a
    Franka pulls one, with a soft Cartesian spring between the commanded and the actual
    hand pose. ``holding_impedance=None`` keeps the stiff OSC throughout.
    """

    def __init__(self, config: TaskConfig | None = None, spec=None, holding_impedance: CartesianImpedance | None = HOLDING_IMPEDANCE) -> None:
        self.placement: DoorPlacement | None = None
        self.hinge_xy = np.array(NOMINAL_HINGE_XY)
        self.door_yaw = NOMINAL_YAW
        self.holding_impedance = holding_impedance
        self._impedance: ImpedanceSwitch | None = None
        super().__init__(config, spec)

    # -- arm control --------------------------------------------------------------------
    @property
    def arm_compliant(self) -> bool:
        """Whether the arm runs the compliant holding impedance now."""
        return self._impedance is not None and self._impedance.compliant

    def step(self, action: np.ndarray) -> Observation:
        """Apply one action (see :meth:`Task.step`); the gripper command and the finger
        opening first decide whether the arm runs stiff or compliant."""
        action = np.asarray(action, dtype=float)
        if action.shape == (8,):
            self._update_compliance(float(action[7]))
        return super().step(action)

    def _update_compliance(self, gripper: float) -> None:
        switch = self._impedance
        if switch is None:
            return
        holding = gripper > 0.0 or self.gripper_width() < RELEASED_WIDTH_M
        if switch.compliant and not holding:
            # The pull is over and the fingers are off the lever: the stiff controller takes
            # over from where the hand is, as a new motion on the robot starts from the
            # measured pose (not from a setpoint the soft spring left centimetres away).
            self._setpoint = self.eef_pose().position
        switch.active = holding

    def _make_env(self):
        return env_class()(**self._env_kwargs())

    def describe_trial(self, trial: int) -> str:
        p = TRIAL_PLACEMENTS[trial]
        x, y = p.hinge_xy()
        return f"trial {trial}: door hinge at ({x:.3f}, {y:.3f}) m, yaw {p.yaw_deg:+.0f} deg (offset {100 * p.dx:+.1f}, {100 * p.dy:+.1f} cm from nominal)"

    # -- scene --------------------------------------------------------------------------
    def target_key(self) -> str:
        return HANDLE_KEY

    def _configure_trial(self, trial: int, rng: np.random.Generator) -> None:
        env = self.env
        model = self.sim.model._model
        self.placement = TRIAL_PLACEMENTS[trial]
        self.hinge_xy = self.placement.hinge_xy() + rng.uniform(-SEED_JITTER_M, SEED_JITTER_M, 2)
        self.door_yaw = NOMINAL_YAW + math.radians(self.placement.yaw_deg + rng.uniform(-SEED_YAW_JITTER_DEG, SEED_YAW_JITTER_DEG))
        quat = [math.cos(self.door_yaw / 2), 0.0, 0.0, math.sin(self.door_yaw / 2)]
        for bid in (env.door_body_id, env.frame_body_id):
            model.body_pos[bid] = [self.hinge_xy[0], self.hinge_xy[1], TABLE_TOP_Z]
            model.body_quat[bid] = quat
        self.sim.data.qpos[env.hinge_qpos_addr] = 0.0
        self.sim.data.qvel[env.hinge_qvel_addr] = 0.0
        # robosuite builds new controllers on every reset: put the switch on the new arm controller
        self._impedance = ImpedanceSwitch(self.robot.part_controllers["right"], self.holding_impedance)

    # -- true state ---------------------------------------------------------------------
    def hinge_angle(self) -> float:
        """True opening angle of the door, radians (0 closed, positive open)."""
        return float(self.sim.data.qpos[self.env.hinge_qpos_addr])

    def door_pose(self) -> Pose:
        """True pose of the (moving) door frame: on the hinge axis at table height."""
        return self.body_pose(self.env.door.root_body)

    def hinge_axis(self) -> tuple[np.ndarray, np.ndarray]:
        """True world (point, unit axis) of the hinge; the point is at the handle's height."""
        frame = self.body_pose(self.env.door_frame.root_body)
        point = frame.transform(np.array([0.0, 0.0, HANDLE_IN_DOOR.pos[2]]))[0]
        return point, frame.rotation.apply([0.0, 0.0, 1.0])

    def handle_pose(self) -> Pose:
        """True pose of the handle frame (rosette centre on the door's front face)."""
        return _compose(self.door_pose(), HANDLE_IN_DOOR)

    def true_grasp_pose(self) -> Pose:
        """World grip-site pose of a grasp on the true, curved lever (for scripted experts)."""
        return _compose(self.handle_pose(), true_grasp_in_handle())

    def true_objects(self) -> dict[str, Pose]:
        return {"handle/door": self.handle_pose()}


def judge(task: DoorOpeningTask) -> Outcome:
    """The outcome classifier of door opening (registered as the spec's ``outcome``)."""
    return classify_door(task.hinge_angle(), SUCCESS_ANGLE)
