"""One definition of the models' inputs, shared by fit and predict (pure numpy).

**Failure-map feature sets** (:data:`FEATURE_SETS`), built from the state a transition starts
from — end-effector position ``pos (n, 3)``, orientation ``quat (n, 4)`` as (x, y, z, w),
binary ``contact (n,)`` — optionally the transition's action ``(n, 8)``
(``[dx, dy, dz, qx, qy, qz, qw, gripper]``, see :mod:`patchdata.tasks.base`) and the target
pose perceived at that time (slot position ``target_pos (n, 3)``, yaw ``target_yaw (n,)``):

============================  =================================================================
``"absolute"``                ``eef_x, eef_y, eef_z, yaw_c2, yaw_s2, tilt, contact`` (world frame)
``"relative"``                ``rel_x, rel_y, rel_z, rel_yaw_c2, rel_yaw_s2, tilt, contact``
``"absolute+action"``         ``"absolute"`` + ``act_dx, act_dy, act_dz, act_dyaw, act_gripper``
``"relative+action"``         ``"relative"`` + the action with its translation in the target frame
============================  =================================================================

Definitions (the decisions):

- **yaw** is the grip yaw: the rotation about world z that turns the pointing-down grip
  orientation :data:`DOWN_MATRIX` (the same matrix as ``patchdata.tasks.base.DOWN_MATRIX``)
  into ``quat``. The Panda's parallel gripper — and every piece (rectangle, circle, square) —
  is unchanged by a half turn about the approach axis, so yaw enters as
  ``(cos 2*yaw, sin 2*yaw)``: continuous (no jump at +-pi, which a GP would see as a cliff)
  and pi-periodic. ``act_dyaw`` (the action's target yaw minus the current yaw) is wrapped to
  [-pi/2, pi/2) for the same reason.
- **tilt** is the angle (radians) between the grip's approach axis (site z) and world -z:
  0 when pointing straight down. Yaw and tilt replace the raw quaternion, whose sign is
  ambiguous (q and -q) and whose four numbers are not independent.
- **relative** positions are ``R_z(-target_yaw) (pos - target_pos)``: the end effector in the
  perceived target slot's frame (z stays vertical); relative yaw is ``yaw - target_yaw``.
  The action's translation is rotated the same way.
- **contact** is 0 or 1 as recorded.

**Skill inputs** (:func:`skill_inputs`): ``[z, pose]`` with the pose columns
``x, y, z, yaw_c2, yaw_s2, tilt`` either in the world (``frame="world"``) or relative to the
perceived target (``frame="relative"``) — the same helper (:func:`pose_features`) as the
failure map's.

Usage::

    from patchdata.models.features import FEATURE_SETS, failure_map_features
    X = failure_map_features("relative", pos=pos, quat=quat, contact=contact,
                             target_pos=slot_pos, target_yaw=slot_yaw)
    FEATURE_SETS["relative"].columns   # ('rel_x', 'rel_y', ...)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from patchdata.vocabulary import Frame

DOWN_MATRIX = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""Grip-site orientation pointing straight down with zero yaw (``patchdata.tasks.base``'s,
repeated so that loading a model does not import the simulator)."""

FRAMES = tuple(f.value for f in Frame)
POSE_COLUMNS = {
    Frame.WORLD: ("eef_x", "eef_y", "eef_z", "yaw_c2", "yaw_s2", "tilt"),
    Frame.RELATIVE: ("rel_x", "rel_y", "rel_z", "rel_yaw_c2", "rel_yaw_s2", "tilt"),
}
ACTION_COLUMNS = ("act_dx", "act_dy", "act_dz", "act_dyaw", "act_gripper")


def _rows(name: str, arr: np.ndarray, width: int | None) -> np.ndarray:
    """``arr`` as a float 2-D array of ``width`` columns (a single row is promoted)."""
    out = np.asarray(arr, dtype=float)
    if width is None:
        out = out.reshape(-1)
        return out
    if out.ndim == 1:
        out = out[None, :]
    if out.ndim != 2 or out.shape[1] != width:
        raise ValueError(f"{name} must have shape (n, {width}), got {np.shape(arr)}")
    return out


def wrap_half_turn(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi/2, pi/2) (equal modulo a half turn)."""
    return (np.asarray(angle, dtype=float) + np.pi / 2) % np.pi - np.pi / 2


def grip_yaw(quat: np.ndarray) -> np.ndarray:
    """Grip yaw (radians) of (x, y, z, w) quaternions, relative to :data:`DOWN_MATRIX`."""
    q = _rows("quat", quat, 4)
    rel = Rotation.from_quat(q) * Rotation.from_matrix(DOWN_MATRIX).inv()
    return rel.as_euler("ZYX")[:, 0]


def tilt(quat: np.ndarray) -> np.ndarray:
    """Angle (radians) between the grip's approach axis and world -z (0: pointing down)."""
    q = _rows("quat", quat, 4)
    approach = Rotation.from_quat(q).apply([0.0, 0.0, 1.0])
    return np.arccos(np.clip(-approach[:, 2], -1.0, 1.0))


def half_turn_yaw_features(yaw: np.ndarray) -> np.ndarray:
    """``(cos 2*yaw, sin 2*yaw)`` columns: a continuous, pi-periodic encoding of yaw."""
    y = np.asarray(yaw, dtype=float).reshape(-1)
    return np.column_stack([np.cos(2 * y), np.sin(2 * y)])


def to_target_frame(vec: np.ndarray, target_yaw: np.ndarray) -> np.ndarray:
    """World vectors ``(n, 3)`` rotated into frames turned by ``target_yaw`` about z."""
    v = _rows("vector", vec, 3)
    yaw = _rows("target_yaw", target_yaw, None)
    if yaw.shape[0] != v.shape[0]:
        raise ValueError(f"target_yaw has {yaw.shape[0]} rows, vectors have {v.shape[0]}")
    c, s = np.cos(yaw), np.sin(yaw)
    return np.column_stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1], v[:, 2]])


def pose_features(
    pos: np.ndarray,
    quat: np.ndarray,
    frame: str = Frame.WORLD,
    target_pos: np.ndarray | None = None,
    target_yaw: np.ndarray | None = None,
) -> np.ndarray:
    """End-effector pose columns :data:`POSE_COLUMNS` ``[frame]``: position, yaw (2), tilt."""
    p = _rows("pos", pos, 3)
    q = _rows("quat", quat, 4)
    if q.shape[0] != p.shape[0]:
        raise ValueError(f"quat has {q.shape[0]} rows, pos has {p.shape[0]}")
    yaw = grip_yaw(q)
    if frame == Frame.WORLD:
        position = p
    elif frame == Frame.RELATIVE:
        if target_pos is None or target_yaw is None:
            raise ValueError("frame='relative' needs target_pos and target_yaw (the perceived target slot)")
        tp = _rows("target_pos", target_pos, 3)
        ty = _rows("target_yaw", target_yaw, None)
        if tp.shape[0] != p.shape[0] or ty.shape[0] != p.shape[0]:
            raise ValueError(f"target_pos/target_yaw need {p.shape[0]} rows, got {tp.shape[0]} and {ty.shape[0]}")
        position = to_target_frame(p - tp, ty)
        yaw = yaw - ty
    else:
        raise ValueError(f"unknown frame {frame!r}; use one of {FRAMES}")
    return np.column_stack([position, half_turn_yaw_features(yaw), tilt(q)])


def action_features(action: np.ndarray, quat: np.ndarray, frame: str = Frame.WORLD, target_yaw: np.ndarray | None = None) -> np.ndarray:
    """Action columns :data:`ACTION_COLUMNS`: translation (in ``frame``), yaw change, gripper."""
    a = _rows("action", action, 8)
    q = _rows("quat", quat, 4)
    if q.shape[0] != a.shape[0]:
        raise ValueError(f"quat has {q.shape[0]} rows, action has {a.shape[0]}")
    delta = a[:, :3]
    if frame == Frame.RELATIVE:
        if target_yaw is None:
            raise ValueError("frame='relative' needs target_yaw (the perceived target slot)")
        delta = to_target_frame(delta, target_yaw)
    elif frame != Frame.WORLD:
        raise ValueError(f"unknown frame {frame!r}; use one of {FRAMES}")
    dyaw = wrap_half_turn(grip_yaw(a[:, 3:7]) - grip_yaw(q))
    return np.column_stack([delta, dyaw, a[:, 7]])


SKILL_ACTION_ENCODING = "frame-translation,yaw-change,gripper"
"""What a skill (or forest imitation policy) predicts, :func:`skill_targets`: the translation
in the skill's frame, the change of grip yaw and the gripper command (the columns
:data:`ACTION_COLUMNS`). Bundles without this encoding predict the raw 8-d world action."""


def skill_targets(action: np.ndarray, eef_quat: np.ndarray, frame: str = Frame.WORLD, target_yaw: np.ndarray | None = None) -> np.ndarray:
    """The skill's regression targets: the action's translation in ``frame``, its grip-yaw
    change from the current orientation and the gripper (:data:`SKILL_ACTION_ENCODING`).

    With the pose input relative to the perceived target, the output must be relative too: a
    world-frame translation or an absolute world orientation differs between the board's
    slots for the same relative state, and a forest averages such targets towards zero."""
    return action_features(action, eef_quat, frame, target_yaw)


def skill_action(output: np.ndarray, eef_quat: np.ndarray, frame: str = Frame.WORLD, target_yaw: np.ndarray | None = None) -> np.ndarray:
    """Inverse of :func:`skill_targets`: 8-d world actions (translation, a downward grip-site
    orientation at the current grip yaw plus the predicted change, gripper)."""
    o = _rows("output", output, len(ACTION_COLUMNS))
    q = _rows("quat", eef_quat, 4)
    delta = o[:, :3]
    if frame == Frame.RELATIVE:
        if target_yaw is None:
            raise ValueError("frame='relative' needs target_yaw (the perceived target slot)")
        delta = to_target_frame(delta, -_rows("target_yaw", target_yaw, None))
    elif frame != Frame.WORLD:
        raise ValueError(f"unknown frame {frame!r}; use one of {FRAMES}")
    yaw = grip_yaw(q) + o[:, 3]
    quat = (Rotation.from_euler("z", yaw[:, None]) * Rotation.from_matrix(DOWN_MATRIX)).as_quat()
    return np.column_stack([delta, quat, o[:, 4]])


@dataclass(frozen=True)
class FeatureSet:
    """A named failure-map input: which frame, whether the action enters, the column names."""

    name: str
    frame: str
    with_action: bool

    @property
    def columns(self) -> tuple[str, ...]:
        """Column names, in order."""
        return POSE_COLUMNS[self.frame] + ("contact",) + (ACTION_COLUMNS if self.with_action else ())

    def build(
        self,
        *,
        pos: np.ndarray,
        quat: np.ndarray,
        contact: np.ndarray,
        action: np.ndarray | None = None,
        target_pos: np.ndarray | None = None,
        target_yaw: np.ndarray | None = None,
    ) -> np.ndarray:
        """The feature matrix ``(n, len(columns))`` of transition-start states."""
        pose = pose_features(pos, quat, self.frame, target_pos, target_yaw)
        c = _rows("contact", contact, None)
        if c.shape[0] != pose.shape[0]:
            raise ValueError(f"contact has {c.shape[0]} rows, pos has {pose.shape[0]}")
        parts = [pose, c[:, None]]
        if self.with_action:
            if action is None:
                raise ValueError(f"feature set {self.name!r} needs the action (n, 8)")
            parts.append(action_features(action, quat, self.frame, target_yaw))
        return np.column_stack(parts)


FEATURE_SETS: dict[str, FeatureSet] = {
    fs.name: fs
    for fs in (
        FeatureSet("absolute", Frame.WORLD, False),
        FeatureSet("relative", Frame.RELATIVE, False),
        FeatureSet("absolute+action", Frame.WORLD, True),
        FeatureSet("relative+action", Frame.RELATIVE, True),
    )
}
"""The failure map's feature sets by name."""


def feature_set(name: str) -> FeatureSet:
    """The registered feature set ``name`` (a clear error naming the known ones otherwise)."""
    try:
        return FEATURE_SETS[name]
    except KeyError:
        raise ValueError(f"unknown feature set {name!r}; known: {sorted(FEATURE_SETS)}") from None


def failure_map_features(name: str, **arrays: np.ndarray) -> np.ndarray:
    """Build feature set ``name`` from keyword arrays (see :meth:`FeatureSet.build`)."""
    return feature_set(name).build(**arrays)


def skill_input_columns(latent_dim: int, frame: str = Frame.WORLD) -> tuple[str, ...]:
    """Column names of :func:`skill_inputs`: ``z0..z{latent_dim-1}`` then the pose."""
    if frame not in FRAMES:
        raise ValueError(f"unknown frame {frame!r}; use one of {FRAMES}")
    return tuple(f"z{i}" for i in range(latent_dim)) + POSE_COLUMNS[frame]


def skill_inputs(
    z: np.ndarray,
    pos: np.ndarray,
    quat: np.ndarray,
    frame: str = Frame.WORLD,
    target_pos: np.ndarray | None = None,
    target_yaw: np.ndarray | None = None,
) -> np.ndarray:
    """The skill's input rows ``[z, pose]`` (columns :func:`skill_input_columns`)."""
    latent = np.asarray(z, dtype=float)
    if latent.ndim == 1:
        latent = latent[None, :]
    pose = pose_features(pos, quat, frame, target_pos, target_yaw)
    if latent.shape[0] != pose.shape[0]:
        raise ValueError(f"z has {latent.shape[0]} rows, pos has {pose.shape[0]}")
    return np.column_stack([latent, pose])


# -- the skill's observation: what the robot senses during the skill --------------------------

SKILL_OBSERVATION_COLUMNS = (
    "rel_x",
    "rel_y",
    "rel_z",
    "rel_yaw_c2",
    "rel_yaw_s2",
    "tilt",
    "gripper_width",
    "contact",
    "force_x",
    "force_y",
    "force_z",
    "touched",
    "sink",
    "held_yaw_error",
    "held_dx",
    "held_dy",
    "held_distance",
)
"""Columns of :func:`skill_observation`: the hand's pose relative to the perceived target, the
gripper's opening (m), binary contact, the wrist force (N, in the target's frame), whether the
hand has touched something since the skill began and how far it has sunk since (m, negative
below the touch-down height; 0 before touch-down), how far the perceived held object is
turned from the perceived target modulo the object's symmetry (radians), where the held
object's centre sits relative to the hand (m, in the target's frame) and how far that centre is
from the target's, horizontally (m). Every column comes
from the robot's own sensing -- its kinematics, gripper, wrist force sensor and the perceived
poses -- never from the simulator's true state."""
SKILL_COLUMN = {name: i for i, name in enumerate(SKILL_OBSERVATION_COLUMNS)}
"""Index of each :data:`SKILL_OBSERVATION_COLUMNS` column."""


def held_yaw_error(held_yaw: np.ndarray, target_yaw: np.ndarray, period: float) -> np.ndarray:
    """Turn of the held object from the target, wrapped to [-period/2, period/2) (0 when
    ``period`` is 0: an object that every turn maps onto itself)."""
    if period <= 0:
        return np.zeros(np.shape(held_yaw))
    d = np.asarray(held_yaw, dtype=float) - np.asarray(target_yaw, dtype=float)
    return (d + period / 2) % period - period / 2


class TouchDown:
    """Latches the hand's height at the first lasting contact of a skill (a robot's own record).

    A piece pressed on the board sits at the touch-down height; a piece that has dropped into
    its slot sits a slot depth below it. Measured against the touch-down, that drop does not
    depend on the perceived target's height, whose error (2 mm) is a sixth of the slot depth.
    Contact must last ``debounce`` observations: the force of the hand's own acceleration can
    cross the contact threshold for a single step.
    """

    def __init__(self, debounce: int = 3) -> None:
        self.z: float | None = None
        self.debounce = debounce
        self._run = 0

    def update(self, eef_z: float, contact: bool) -> tuple[float, float]:
        """``(touched, sink)`` after this observation (see :data:`SKILL_OBSERVATION_COLUMNS`)."""
        self._run = self._run + 1 if contact else 0
        if self.z is None and self._run >= self.debounce:
            self.z = float(eef_z)
        return (1.0, float(eef_z) - self.z) if self.z is not None else (0.0, 0.0)

    @staticmethod
    def replay(eef_z: np.ndarray, contact: np.ndarray) -> np.ndarray:
        """``(n, 2)`` columns ``touched, sink`` of a recorded sequence, as the latch gives them live."""
        latch = TouchDown()
        return np.array([latch.update(z, bool(c)) for z, c in zip(np.asarray(eef_z, dtype=float), np.asarray(contact))]).reshape(-1, 2)


def skill_observation(
    pos: np.ndarray,
    quat: np.ndarray,
    gripper_width: np.ndarray,
    contact: np.ndarray,
    force: np.ndarray,
    touch: np.ndarray,
    target_pos: np.ndarray,
    target_yaw: np.ndarray,
    held_error: np.ndarray,
    held_pos: np.ndarray,
) -> np.ndarray:
    """Rows of :data:`SKILL_OBSERVATION_COLUMNS` (``touch``: the ``(n, 2)`` of :class:`TouchDown`;
    ``held_error``: :func:`held_yaw_error`; ``held_pos``: the held object's perceived position,
    world frame)."""
    pose = pose_features(pos, quat, Frame.RELATIVE, target_pos, target_yaw)
    n = pose.shape[0]
    width = _rows("gripper_width", gripper_width, None)
    c = _rows("contact", contact, None)
    f = to_target_frame(_rows("force", force, 3), target_yaw)
    t = _rows("touch", touch, 2)
    h = _rows("held_error", held_error, None)
    offset = to_target_frame(_rows("held_pos", held_pos, 3) - _rows("pos", pos, 3), target_yaw)[:, :2]
    if not (width.shape[0] == c.shape[0] == f.shape[0] == t.shape[0] == h.shape[0] == offset.shape[0] == n):
        raise ValueError(f"skill_observation needs {n} rows of every input")
    distance = np.linalg.norm(pose[:, :2] + offset, axis=1)
    return np.column_stack([pose, width, c, f, t, h, offset, distance])


def toward_axes(rows: np.ndarray) -> np.ndarray:
    """Per observation row, the unit vector (target frame, horizontal) from the held object's
    centre towards the target's: the first axis of :data:`TOWARD_ENCODING`'s frame ((1, 0)
    where the two coincide)."""
    r = np.atleast_2d(rows)
    to_target = -(r[:, [SKILL_COLUMN["rel_x"], SKILL_COLUMN["rel_y"]]] + r[:, [SKILL_COLUMN["held_dx"], SKILL_COLUMN["held_dy"]]])
    norm = np.linalg.norm(to_target, axis=1, keepdims=True)
    return np.where(norm > 1e-6, to_target / np.maximum(norm, 1e-12), np.array([[1.0, 0.0]]))


TOWARD_ENCODING = "lead-toward-target,yaw-change,gripper"
""":data:`LEAD_ENCODING` with the lead's horizontal part in the frame that points from the held
object towards the target (towards, to its left): "slide 5 mm towards the slot" is then one
value wherever the piece is, where in the target's frame it is a direction that a forest can
only know where demonstrations went (docs/training.md)."""


def to_toward_frame(outputs: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Skill outputs (target frame) with the lead's horizontal part turned into the toward frame."""
    o = np.array(np.atleast_2d(outputs), dtype=float)
    a = toward_axes(rows)
    x, y = o[:, 0].copy(), o[:, 1].copy()
    o[:, 0], o[:, 1] = a[:, 0] * x + a[:, 1] * y, -a[:, 1] * x + a[:, 0] * y
    return o


def from_toward_frame(outputs: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_toward_frame`."""
    o = np.array(np.atleast_2d(outputs), dtype=float)
    a = toward_axes(rows)
    u, v = o[:, 0].copy(), o[:, 1].copy()
    o[:, 0], o[:, 1] = a[:, 0] * u - a[:, 1] * v, a[:, 1] * u + a[:, 0] * v
    return o


LEAD_ENCODING = "lead-in-frame,yaw-change,gripper"
"""A skill predicting the *lead*: where its setpoint should be relative to the measured hand
(translation in the target's frame), the change of grip yaw and the gripper. Pressing then
means a lead of a few millimetres below the hand -- a bounded force, whatever the setpoint
did before -- and the same observation always asks for the same action."""


def lead_targets(action: np.ndarray, commanded: np.ndarray, eef_pos: np.ndarray, eef_quat: np.ndarray, target_yaw: np.ndarray) -> np.ndarray:
    """Regression targets of :data:`LEAD_ENCODING` from recorded (intended) actions: the setpoint
    each action asked for, ``commanded + delta``, relative to the measured hand, in the target frame."""
    a = _rows("action", action, 8)
    lead = _rows("commanded", commanded, 3) + a[:, :3] - _rows("eef_pos", eef_pos, 3)
    return np.column_stack([to_target_frame(lead, target_yaw), action_features(a, eef_quat, Frame.WORLD)[:, 3:]])


def lead_action(output: np.ndarray, eef_pos: np.ndarray, eef_quat: np.ndarray, commanded: np.ndarray, target_yaw: np.ndarray) -> np.ndarray:
    """Inverse of :func:`lead_targets`: 8-d world actions that put the setpoint at the hand plus the lead."""
    o = _rows("output", output, len(ACTION_COLUMNS))
    world = skill_action(o, eef_quat, Frame.RELATIVE, target_yaw)
    world[:, :3] = _rows("eef_pos", eef_pos, 3) + world[:, :3] - _rows("commanded", commanded, 3)
    return world
