"""The robot layer of an episode recording: the recorded arm, the planner's arm, and both at a surprise.

Three things are drawn under ``world/robot`` (one switch in the blueprint hides them all):

- ``arm/<link>`` -- the Panda as it moved: each link's mesh, logged once and statically in the
  link's frame, and the link's pose per frame from the recorded simulator state through
  MuJoCo's forward kinematics (:class:`patchdata.viewer.robot_model.RobotModel`). The base
  and the mount do not move: their poses are static too.
- ``ghost/<link>`` -- the planner's approximate model at the current waypoint's ``q`` (the
  joint configuration it expects the transition to end in), translucent, coarser meshes
  (static), a pose wherever the waypoint changes (:class:`GhostTrack`), hidden outside the
  plan's phases (once the plan hands over, the arms of the surprise below take its place).
  Its fingers are open where the waypoint opens the gripper, else as the recorded fingers
  when the waypoint began.
- ``unexpected/expected`` and ``unexpected/observed`` -- at each unexpected transition, the
  model's arm at that waypoint (red) beside the arm as observed at that frame (amber), each
  one mesh of the whole arm in world coordinates logged at the transition's frame, so both
  stay in view while the expert takes over.

Beside them, ``world/plan/grip_path`` is each plan's grip-site path through its waypoints'
``q`` (the model's expected end-effector positions), next to the waypoint targets.

A recorded episode goes in as columns (:func:`log_robot`, one ``send_columns`` per link);
the live logger draws the same entities a frame at a time (:class:`LiveRobot`).

Usage::

    log_robot(rec, episode, fps)            # a whole recorded episode

    live = LiveRobot(rec)                   # while recording: at the recording's current time
    live.log_plan(frame_index, plan_dict)
    live.log_frame(frame)
    live.log_transition(record)
"""

from __future__ import annotations

import sys

import numpy as np
import rerun as rr

from patchdata.dataset.mcap_episode import EpisodeData
from patchdata.viewer import entities as E
from patchdata.viewer.robot_cache import panda
from patchdata.viewer.robot_model import ARM_DETAIL, ARM_JOINTS, GHOST_DETAIL, MeshDetail, RobotModel, RobotStateError
from patchdata.vocabulary import Phase

GHOST_PHASES = (Phase.PLAN, Phase.REPLAN)
"""Phases in which a plan's waypoint is executing (the ghost follows it)."""
FINGER_OPEN = 0.04
"""Finger joint position of an open Panda gripper (the planner's model opens to this)."""
FINGER_JOINT = ARM_JOINTS
"""Index of the first finger joint in a robot joint row (the second is its mirror)."""
HIDDEN_SCALE = 1e-6
"""Scale of a hidden ghost's links. Rerun has no visibility that changes over time; a link
shrunk to a micrometre shows nothing (scale 0 would do too, but the viewer warns that the
transform is not invertible)."""


def _mesh(robot: RobotModel, detail: MeshDetail, link: str, color: E.RGBA | None):
    mesh = robot.meshes(detail)[robot.link_names.index(link)]
    if color is None:
        return rr.Mesh3D(vertex_positions=mesh.vertices, triangle_indices=mesh.faces, vertex_normals=mesh.normals, vertex_colors=mesh.colors)
    return rr.Mesh3D(vertex_positions=mesh.vertices, triangle_indices=mesh.faces, vertex_normals=mesh.normals, albedo_factor=color)


def log_link_meshes(
    rec: rr.RecordingStream, robot: RobotModel, root: str, detail: MeshDetail, links, color: E.RGBA | None = None, static: bool = False
) -> None:
    """Log the meshes of ``links`` under ``root`` (at the current time, or statically), in their own frames."""
    for link in links:
        rec.log(E.link_entity(root, link), _mesh(robot, detail, link, color), static=static)


def log_arm_static(rec: rr.RecordingStream, robot: RobotModel) -> None:
    """The recorded arm's static part: every link's mesh, and the pose of the links that never move."""
    log_link_meshes(rec, robot, E.ROBOT_ARM, ARM_DETAIL, robot.link_names, static=True)
    pos, quat = robot.link_poses(np.zeros(len(robot.joint_names)))
    for k, link in enumerate(robot.link_names):
        if not robot.moving[k]:
            rec.log(E.link_entity(E.ROBOT_ARM, link), rr.Transform3D(translation=pos[0, k], quaternion=quat[0, k]), static=True)


def send_link_poses(rec: rr.RecordingStream, robot: RobotModel, root: str, qpos: np.ndarray, index: list, scales: np.ndarray | None = None) -> None:
    """Send the moving links' poses for each joint row of ``qpos`` as one Transform3D column per link.

    With ``scales`` (one per row) every pose also gets that scale (:data:`HIDDEN_SCALE` hides the link).
    """
    pos, quat = robot.link_poses(qpos)
    scale = None if scales is None else np.repeat(np.asarray(scales, dtype=np.float64)[:, None], 3, axis=1)
    for k, link in enumerate(robot.link_names):
        if robot.moving[k]:
            rec.send_columns(E.link_entity(root, link), index, rr.Transform3D.columns(translation=pos[:, k], quaternion=quat[:, k], scale=scale))


def log_link_poses(rec: rr.RecordingStream, robot: RobotModel, root: str, qpos: np.ndarray, scale: float | None = None) -> None:
    """Log the moving links' poses for one joint row, at the recording's current time (``scale``: see :func:`send_link_poses`)."""
    pos, quat = robot.link_poses(qpos)
    for k, link in enumerate(robot.link_names):
        if robot.moving[k]:
            rec.log(E.link_entity(root, link), rr.Transform3D(translation=pos[0, k], quaternion=quat[0, k], scale=None if scale is None else [scale] * 3))


def current_plan_record(plans: list[dict], frame: int) -> dict | None:
    """The last ``/plan`` record logged at or before ``frame`` (the plan then executing)."""
    best = None
    for record in plans:
        if record["frame_index"] <= frame and (best is None or record["frame_index"] >= best["frame_index"]):
            best = record
    return best


def current_plan(plans: list[dict], frame: int) -> dict | None:
    """The plan executing at ``frame`` (see :func:`current_plan_record`)."""
    record = current_plan_record(plans, frame)
    return record["plan"] if record is not None else None


def waypoint_qpos(plan: dict | None, waypoint: int, fingers: float) -> np.ndarray | None:
    """The model's joint row at a plan's waypoint: its ``q``, the fingers open or at ``fingers``."""
    if plan is None or waypoint < 0:
        return None
    for wp in plan.get("waypoints", []):
        if wp["index"] == waypoint:
            f = FINGER_OPEN if wp.get("gripper", -1.0) <= 0 else fingers
            return np.concatenate([np.asarray(wp["q"], dtype=np.float64)[:ARM_JOINTS], [f, -f]])
    return None


def grip_path(robot: RobotModel, plan: dict) -> np.ndarray:
    """The model's grip-site positions at each waypoint's ``q`` (fingers do not move it)."""
    rows = [waypoint_qpos(plan, wp["index"], FINGER_OPEN) for wp in plan.get("waypoints", [])]
    return robot.grip_positions(np.array(rows)) if rows else np.zeros((0, 3))


def _indexes(frames: np.ndarray, fps: int) -> list[rr.TimeColumn]:
    frames = np.asarray(frames, dtype=np.int64)
    return [rr.TimeColumn(E.TIMELINE_FRAME, sequence=frames), rr.TimeColumn(E.TIMELINE_TIME, duration=frames / float(fps))]


class GhostTrack:
    """When the planner's arm moves, where to, and when it is hidden.

    During a plan phase the ghost goes to the current waypoint's ``q``; a pose is logged only
    where the (plan, waypoint) pair changes, since a transform holds until the next one.
    Outside a plan phase (before the plan, once the expert or a skill has taken over) the
    ghost is hidden: its pose gets :data:`HIDDEN_SCALE`. Frame 0 always gets a row, so that the ghost's
    static meshes never show without a pose. The bulk and the live loggers share this rule
    and so log the same rows.
    """

    def __init__(self) -> None:
        self._last: tuple[int, int] | None = None
        self._row: np.ndarray | None = None
        self._shown = False
        self.started = False
        """Whether a plan waypoint has been shown (the ghost's meshes are needed)."""

    def row(self, frame: int, phase: str, waypoint: int, plan_record: dict | None, qpos: np.ndarray) -> tuple[np.ndarray, float] | None:
        """The ghost's joint row and scale (1 shown, :data:`HIDDEN_SCALE` hidden) to log at ``frame``, or None.

        ``qpos`` is the recorded joint row of the frame (its fingers close the ghost's
        gripper where the waypoint closes it).
        """
        row, key = None, None
        if phase in GHOST_PHASES and plan_record is not None:
            row = waypoint_qpos(plan_record["plan"], waypoint, float(qpos[FINGER_JOINT]))
            key = (int(plan_record["frame_index"]), waypoint) if row is not None else None
        if key is None:
            if frame == 0 or self._shown:
                self._shown = False
                self._last = None
                self._row = self._row if self._row is not None else np.asarray(qpos, dtype=np.float64)
                return self._row, HIDDEN_SCALE
            return None
        if key == self._last:
            return None
        self._last, self._row, self._shown, self.started = key, row, True, True
        return row, 1.0


def ghost_rows(episode: EpisodeData, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """The ghost's rows: frames, joint rows, scales, and whether a plan waypoint was ever shown (see :class:`GhostTrack`)."""
    track = GhostTrack()
    frames, rows, scales = [], [], []
    for i in range(episode.n_frames):
        out = track.row(i, episode.phase[i], int(episode.waypoint_index[i]), current_plan_record(episode.plans, i), qpos[i])
        if out is not None:
            frames.append(i)
            rows.append(out[0])
            scales.append(out[1])
    return np.array(frames, dtype=np.int64), np.array(rows).reshape(-1, qpos.shape[1]), np.array(scales), track.started


def unexpected_rows(episode: EpisodeData, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frames of the unexpected transitions (with a frame recorded after them), expected and observed joint rows."""
    frames, expected, observed = [], [], []
    for record in episode.transitions:
        f = int(record["frame_index"])
        if record["transition"]["label"] == "expected" or f >= episode.n_frames:
            continue
        row = waypoint_qpos(current_plan(episode.plans, f), int(record["waypoint_index"]), float(qpos[f, FINGER_JOINT]))
        if row is not None:
            frames.append(f)
            expected.append(row)
            observed.append(qpos[f])
    shape = (-1, qpos.shape[1])
    return np.array(frames, dtype=np.int64), np.array(expected).reshape(shape), np.array(observed).reshape(shape)


def _arm_mesh(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, color: E.RGBA) -> rr.Mesh3D:
    return rr.Mesh3D(vertex_positions=vertices, triangle_indices=faces, vertex_normals=normals, albedo_factor=color)


def send_posed_arms(rec: rr.RecordingStream, robot: RobotModel, entity: str, frames: np.ndarray, rows: np.ndarray, color: E.RGBA, fps: int) -> None:
    """One whole-arm mesh in world coordinates per frame (a snapshot; the view keeps every one up to the cursor)."""
    posed = [robot.posed_mesh(GHOST_DETAIL, row) for row in rows]
    nv, nt = [len(p[0]) for p in posed], [len(p[1]) for p in posed]
    columns = [
        *rr.Mesh3D.columns(vertex_positions=np.concatenate([p[0] for p in posed]), vertex_normals=np.concatenate([p[2] for p in posed])).partition(nv),
        *rr.Mesh3D.columns(triangle_indices=np.concatenate([p[1] for p in posed])).partition(nt),
        *rr.Mesh3D.columns(albedo_factor=np.array([color] * len(posed), dtype=np.uint8)),
    ]
    rec.send_columns(entity, _indexes(frames, fps), columns)


def log_robot(rec: rr.RecordingStream, episode: EpisodeData, fps: int) -> None:
    """Log the whole robot layer of a recorded episode (see the module docstring)."""
    if not episode.n_frames:
        return
    robot = panda()
    try:
        qpos = robot.qpos_from_sim_states(episode.sim_states, episode.joint_pos)
    except RobotStateError as exc:
        print(f"patchdata view: {episode.path.name}: the robot is not drawn: {exc}", file=sys.stderr)
        return
    log_arm_static(rec, robot)
    send_link_poses(rec, robot, E.ROBOT_ARM, qpos, _indexes(np.arange(episode.n_frames), fps))

    frames, rows, scales, started = ghost_rows(episode, qpos)
    if started:
        log_link_meshes(rec, robot, E.ROBOT_GHOST, GHOST_DETAIL, robot.moving_links, E.GHOST_COLOR, static=True)
    if len(frames):
        send_link_poses(rec, robot, E.ROBOT_GHOST, rows, _indexes(frames, fps), scales)

    frames, expected, observed = unexpected_rows(episode, qpos)
    if len(frames):
        send_posed_arms(rec, robot, E.ROBOT_UNEXPECTED_EXPECTED, frames, expected, E.EXPECTED_ARM_COLOR, fps)
        send_posed_arms(rec, robot, E.ROBOT_UNEXPECTED_OBSERVED, frames, observed, E.OBSERVED_ARM_COLOR, fps)

    plans = [(r["frame_index"], grip_path(robot, r["plan"])) for r in episode.plans]
    plans = [p for p in plans if len(p[1])]
    if plans:
        rec.send_columns(
            E.PLAN_GRIP_PATH,
            _indexes(np.array([p[0] for p in plans]), fps),
            rr.LineStrips3D.columns(
                strips=[p[1].astype(np.float32) for p in plans],
                radii=np.full(len(plans), 0.0012, dtype=np.float32),
                colors=np.array([E.GRIP_PATH_COLOR] * len(plans), dtype=np.uint8),
            ),
        )


class LiveRobot:
    """The robot layer logged a row at a time at the recording's current time (``record --viz``).

    The recorder writes an unexpected transition at frame ``f`` before frame ``f`` itself
    (frame ``f`` holds the state the transition ended in), so both arms of a surprise are
    drawn when that frame arrives, as the bulk logger draws them.
    """

    def __init__(self, rec: rr.RecordingStream) -> None:
        self.rec = rec
        self.robot = panda()
        self.plan_record: dict | None = None
        self._ghost = GhostTrack()
        self._ghost_meshes = False
        self._pending: tuple[int, dict | None, int] | None = None
        log_arm_static(rec, self.robot)

    def log_plan(self, frame_index: int, plan: dict) -> None:
        """A new plan: its grip-site path now, its waypoints for the ghost from now on."""
        self.plan_record = {"frame_index": frame_index, "plan": plan}
        path = grip_path(self.robot, plan)
        if len(path):
            self.rec.log(E.PLAN_GRIP_PATH, rr.LineStrips3D([path.astype(np.float32)], radii=0.0012, colors=[E.GRIP_PATH_COLOR]))

    def log_frame(self, frame) -> None:
        """One recorded frame (a :class:`patchdata.dataset.mcap_episode.Frame`): the arm, the ghost, a pending surprise."""
        robot, rec = self.robot, self.rec
        qpos = robot.qpos_from_sim_states(np.asarray(frame.sim_state)[None], np.asarray(frame.joint_pos)[None])[0]
        log_link_poses(rec, robot, E.ROBOT_ARM, qpos)
        ghost = self._ghost.row(frame.index, frame.phase, int(frame.waypoint_index), self.plan_record, qpos)
        if self._ghost.started and not self._ghost_meshes:
            log_link_meshes(rec, robot, E.ROBOT_GHOST, GHOST_DETAIL, robot.moving_links, E.GHOST_COLOR, static=True)
            self._ghost_meshes = True
        if ghost is not None:
            log_link_poses(rec, robot, E.ROBOT_GHOST, *ghost)
        if self._pending is not None and self._pending[0] == frame.index:
            _, plan, waypoint = self._pending
            self._pending = None
            expected = waypoint_qpos(plan, waypoint, float(qpos[FINGER_JOINT]))
            if expected is not None:
                rec.log(E.ROBOT_UNEXPECTED_EXPECTED, _arm_mesh(*robot.posed_mesh(GHOST_DETAIL, expected), E.EXPECTED_ARM_COLOR))
                rec.log(E.ROBOT_UNEXPECTED_OBSERVED, _arm_mesh(*robot.posed_mesh(GHOST_DETAIL, qpos), E.OBSERVED_ARM_COLOR))

    def log_transition(self, record: dict) -> None:
        """A labelled transition: an unexpected one is drawn with the frame it ended in."""
        if record["transition"]["label"] != "expected":
            plan = self.plan_record["plan"] if self.plan_record is not None else None
            self._pending = (int(record["frame_index"]), plan, int(record["waypoint_index"]))
