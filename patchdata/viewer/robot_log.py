"""The robot layer of an episode recording: the recorded arm, the planner's arm, and both at a surprise.

Three things are drawn under ``world/robot`` (one switch in the blueprint hides them all):

- ``arm/<link>`` -- the Panda as it moved: each link's mesh, logged once and statically in the
  link's frame, and the link's pose per frame from the recorded simulator state through
  MuJoCo's forward kinematics (:class:`patchdata.viewer.robot_model.RobotModel`). The base
  and the mount do not move: their poses are static too.
- ``ghost/<link>`` -- the planner's approximate model at the current waypoint's ``q`` (the
  joint configuration it expects the transition to end in), translucent, on every frame of a
  plan phase; after the plan hands over it stays at the waypoint where the plan stopped.
  Its fingers are open where the waypoint opens the gripper, else as the recorded fingers.
- ``unexpected/expected/<link>`` and ``unexpected/observed/<link>`` -- at each unexpected
  transition, the model's arm at that waypoint (red) beside the arm as observed at that
  frame (white), so the two remain in view while the expert takes over.

Beside them, ``world/plan/grip_path`` is each plan's grip-site path through its waypoints'
``q`` (the model's expected end-effector positions), next to the waypoint targets.

A recorded episode goes in as columns (:func:`log_robot`, one ``send_columns`` per link);
the live logger draws the same entities a frame at a time (:class:`LiveRobot`).

Usage::

    log_robot(rec, episode, fps)            # a whole recorded episode

    live = LiveRobot(rec)                   # while recording: at the recording's current time
    live.log_plan(plan_dict)
    live.log_frame(frame)
    live.log_transition(record)
"""

from __future__ import annotations

import sys

import numpy as np
import rerun as rr

from patchdata.dataset.mcap_episode import EpisodeData
from patchdata.viewer import entities as E
from patchdata.viewer.robot_model import ARM_DETAIL, ARM_JOINTS, GHOST_DETAIL, MeshDetail, RobotModel, RobotStateError, panda

GHOST_PHASES = ("plan", "replan")
"""Phases in which a plan's waypoint is executing (the ghost follows it)."""
FINGER_OPEN = 0.04
"""Finger joint position of an open Panda gripper (the planner's model opens to this)."""
FINGER_JOINT = ARM_JOINTS
"""Index of the first finger joint in a robot joint row (the second is its mirror)."""


def _mesh(robot: RobotModel, detail: MeshDetail, link: str, color: E.RGBA | None):
    mesh = robot.meshes(detail)[robot.link_names.index(link)]
    if color is None:
        return rr.Mesh3D(vertex_positions=mesh.vertices, triangle_indices=mesh.faces, vertex_normals=mesh.normals, vertex_colors=mesh.colors)
    return rr.Mesh3D(vertex_positions=mesh.vertices, triangle_indices=mesh.faces, vertex_normals=mesh.normals, albedo_factor=color)


def log_link_meshes(rec: rr.RecordingStream, robot: RobotModel, root: str, detail: MeshDetail, links, color: E.RGBA | None = None, static: bool = False) -> None:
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


def send_link_poses(rec: rr.RecordingStream, robot: RobotModel, root: str, qpos: np.ndarray, index: list) -> None:
    """Send the moving links' poses for each joint row of ``qpos`` as one Transform3D column per link."""
    pos, quat = robot.link_poses(qpos)
    for k, link in enumerate(robot.link_names):
        if robot.moving[k]:
            rec.send_columns(E.link_entity(root, link), index, rr.Transform3D.columns(translation=pos[:, k], quaternion=quat[:, k]))


def log_link_poses(rec: rr.RecordingStream, robot: RobotModel, root: str, qpos: np.ndarray) -> None:
    """Log the moving links' poses for one joint row, at the recording's current time."""
    pos, quat = robot.link_poses(qpos)
    for k, link in enumerate(robot.link_names):
        if robot.moving[k]:
            rec.log(E.link_entity(root, link), rr.Transform3D(translation=pos[0, k], quaternion=quat[0, k]))


def current_plan(plans: list[dict], frame: int) -> dict | None:
    """The last ``/plan`` record logged at or before ``frame`` (the plan then executing)."""
    best = None
    for record in plans:
        if record["frame_index"] <= frame and (best is None or record["frame_index"] >= best["frame_index"]):
            best = record
    return best["plan"] if best is not None else None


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


def _send_meshes_at(rec: rr.RecordingStream, robot: RobotModel, root: str, detail: MeshDetail, color: E.RGBA, frame: int, fps: int) -> None:
    """The moving links' translucent meshes as one temporal row at ``frame`` (nothing shows before it)."""
    meshes = robot.meshes(detail)
    for k, link in enumerate(robot.link_names):
        if not robot.moving[k]:
            continue
        mesh = meshes[k]
        columns = [
            *rr.Mesh3D.columns(vertex_positions=mesh.vertices, vertex_normals=mesh.normals).partition([len(mesh.vertices)]),
            *rr.Mesh3D.columns(triangle_indices=mesh.faces).partition([len(mesh.faces)]),
            *rr.Mesh3D.columns(albedo_factor=[color]),
        ]
        rec.send_columns(E.link_entity(root, link), _indexes(np.array([frame]), fps), columns)


def ghost_rows(episode: EpisodeData, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Frames of a plan phase with a waypoint, and the model's joint row at each frame's waypoint."""
    frames, rows = [], []
    for i in range(episode.n_frames):
        if episode.phase[i] not in GHOST_PHASES:
            continue
        row = waypoint_qpos(current_plan(episode.plans, i), int(episode.waypoint_index[i]), qpos[i, FINGER_JOINT])
        if row is not None:
            frames.append(i)
            rows.append(row)
    return np.array(frames, dtype=np.int64), np.array(rows).reshape(-1, qpos.shape[1])


def unexpected_rows(episode: EpisodeData, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frames of the unexpected transitions (with a frame recorded after them), expected and observed joint rows."""
    frames, expected, observed = [], [], []
    for record in episode.transitions:
        f = int(record["frame_index"])
        if record["transition"]["label"] == "expected" or f >= episode.n_frames:
            continue
        row = waypoint_qpos(current_plan(episode.plans, f), int(record["waypoint_index"]), qpos[f, FINGER_JOINT])
        if row is not None:
            frames.append(f)
            expected.append(row)
            observed.append(qpos[f])
    shape = (-1, qpos.shape[1])
    return np.array(frames, dtype=np.int64), np.array(expected).reshape(shape), np.array(observed).reshape(shape)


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

    frames, rows = ghost_rows(episode, qpos)
    if len(frames):
        _send_meshes_at(rec, robot, E.ROBOT_GHOST, GHOST_DETAIL, E.GHOST_COLOR, int(frames[0]), fps)
        send_link_poses(rec, robot, E.ROBOT_GHOST, rows, _indexes(frames, fps))

    frames, expected, observed = unexpected_rows(episode, qpos)
    if len(frames):
        for root, color, rows in ((E.ROBOT_UNEXPECTED_EXPECTED, E.EXPECTED_ARM_COLOR, expected), (E.ROBOT_UNEXPECTED_OBSERVED, E.OBSERVED_ARM_COLOR, observed)):
            _send_meshes_at(rec, robot, root, GHOST_DETAIL, color, int(frames[0]), fps)
            send_link_poses(rec, robot, root, rows, _indexes(frames, fps))

    plans = [(r["frame_index"], grip_path(robot, r["plan"])) for r in episode.plans]
    plans = [p for p in plans if len(p[1])]
    if plans:
        rec.send_columns(E.PLAN_GRIP_PATH, _indexes(np.array([p[0] for p in plans]), fps), rr.LineStrips3D.columns(
            strips=[p[1].astype(np.float32) for p in plans], radii=np.full(len(plans), 0.0012, dtype=np.float32),
            colors=np.array([E.GRIP_PATH_COLOR] * len(plans), dtype=np.uint8),
        ))


class LiveRobot:
    """The robot layer logged a row at a time at the recording's current time (``record --viz``).

    The recorder writes an unexpected transition at frame ``f`` before frame ``f`` itself
    (frame ``f`` holds the state the transition ended in), so both arms of a surprise are
    drawn when that frame arrives, as the bulk logger draws them.
    """

    def __init__(self, rec: rr.RecordingStream) -> None:
        self.rec = rec
        self.robot = panda()
        self.plan: dict | None = None
        self._ghost_shown = False
        self._surprises_shown = False
        self._pending: tuple[int, dict | None, int] | None = None
        log_arm_static(rec, self.robot)

    def log_plan(self, plan: dict) -> None:
        """A new plan: its grip-site path now, its waypoints for the ghost from now on."""
        self.plan = plan
        path = grip_path(self.robot, plan)
        if len(path):
            self.rec.log(E.PLAN_GRIP_PATH, rr.LineStrips3D([path.astype(np.float32)], radii=0.0012, colors=[E.GRIP_PATH_COLOR]))

    def log_frame(self, frame) -> None:
        """One recorded frame (a :class:`patchdata.dataset.mcap_episode.Frame`): the arm, the ghost, a pending surprise."""
        robot = self.robot
        qpos = robot.qpos_from_sim_states(np.asarray(frame.sim_state)[None], np.asarray(frame.joint_pos)[None])[0]
        fingers = float(qpos[FINGER_JOINT])
        log_link_poses(self.rec, robot, E.ROBOT_ARM, qpos)
        if frame.phase in GHOST_PHASES:
            row = waypoint_qpos(self.plan, int(frame.waypoint_index), fingers)
            if row is not None:
                if not self._ghost_shown:
                    log_link_meshes(self.rec, robot, E.ROBOT_GHOST, GHOST_DETAIL, robot.moving_links, E.GHOST_COLOR)
                    self._ghost_shown = True
                log_link_poses(self.rec, robot, E.ROBOT_GHOST, row)
        if self._pending is not None and self._pending[0] == frame.index:
            _, plan, waypoint = self._pending
            self._pending = None
            expected = waypoint_qpos(plan, waypoint, fingers)
            if expected is None:
                return
            if not self._surprises_shown:
                for root, color in ((E.ROBOT_UNEXPECTED_EXPECTED, E.EXPECTED_ARM_COLOR), (E.ROBOT_UNEXPECTED_OBSERVED, E.OBSERVED_ARM_COLOR)):
                    log_link_meshes(self.rec, robot, root, GHOST_DETAIL, robot.moving_links, color)
                self._surprises_shown = True
            log_link_poses(self.rec, robot, E.ROBOT_UNEXPECTED_EXPECTED, expected)
            log_link_poses(self.rec, robot, E.ROBOT_UNEXPECTED_OBSERVED, qpos)

    def log_transition(self, record: dict) -> None:
        """A labelled transition: an unexpected one is drawn with the frame it ended in."""
        if record["transition"]["label"] != "expected":
            self._pending = (int(record["frame_index"]), self.plan, int(record["waypoint_index"]))
